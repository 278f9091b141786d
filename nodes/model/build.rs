//! Embed the shipped weights (`models/*.safetensors` at the workspace root)
//! so that every binary carries its model. A missing file embeds as empty,
//! and loading it then fails with a message that says so.

use std::path::Path;

fn main() {
    let out = std::env::var("OUT_DIR").expect("OUT_DIR");
    let models = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    for name in ["mountnet-default.safetensors", "mountnet-paper.safetensors"] {
        let src = models.join(name);
        println!("cargo:rerun-if-changed={}", src.display());
        let bytes = std::fs::read(&src).unwrap_or_default();
        std::fs::write(Path::new(&out).join(name), bytes).expect("write embedded weights");
    }
}
