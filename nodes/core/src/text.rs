//! Wording shared by the messages users read.

/// `n` things, singular for one: "1 gap", "2 gaps". For nouns whose plural
/// adds an "s".
pub fn count(n: u64, thing: &str) -> String {
    format!("{n} {thing}{}", if n == 1 { "" } else { "s" })
}

#[cfg(test)]
mod tests {
    use super::count;

    #[test]
    fn one_is_singular_and_the_rest_plural() {
        assert_eq!((count(0, "drive"), count(1, "drive"), count(2, "gap")), ("0 drives".into(), "1 drive".into(), "2 gaps".into()));
    }
}
