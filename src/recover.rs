//! `mountnet recover`: repair an MCAP file whose writer was killed or that was cut short.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use mountnet_core::mcap_io::recover_mcap;

/// Repair an MCAP file whose writer was killed or that was cut short: write every readable message to a valid, finished file.
#[derive(Args, Debug)]
pub struct RecoverArgs {
    /// The damaged or unfinished MCAP file.
    pub input: PathBuf,
    /// Where to write the repaired file (default: INPUT with `.recovered.mcap` in place of `.mcap`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

fn default_out(input: &std::path::Path) -> PathBuf {
    let stem = input.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into());
    input.with_file_name(format!("{stem}.recovered.mcap"))
}

/// Run the command: recover, then print what was recovered and what was dropped.
pub fn run(a: RecoverArgs) -> Result<()> {
    let out = a.out.clone().unwrap_or_else(|| default_out(&a.input));
    let r = recover_mcap(&a.input, &out)?;
    let state = if r.had_footer { "finished (it has a footer)" } else { "unfinished (no footer)" };
    println!("{}: {} bytes, {state}", a.input.display(), r.input_bytes);
    println!("  schemas {}, channels {}, metadata records {}, attachments {}", r.schemas, r.channels, r.metadata, r.attachments);
    let width = r.messages.keys().map(|t| t.len()).max().unwrap_or(0);
    for (topic, n) in &r.messages {
        println!("  {topic:<width$}  {n} messages");
    }
    println!("  {:<width$}  {} messages", "total", r.total_messages());
    if r.orphan_messages > 0 {
        println!("  dropped {} messages whose channel record was unreadable", r.orphan_messages);
    }
    if r.damaged_records > 0 {
        println!("  skipped {} damaged records ({} bytes); first: {}", r.damaged_records, r.damaged_bytes, r.first_damage.as_deref().unwrap_or("?"));
    }
    match &r.tail_kind {
        None => println!("  the file ends on a record boundary: 0 bytes dropped at the tail"),
        Some(kind) if r.tail_messages > 0 => println!(
            "  tail: the last {} bytes (from byte {}) are {kind}; {} messages salvaged from it (not CRC-checked), the rest dropped",
            r.tail_bytes, r.tail_offset, r.tail_messages
        ),
        Some(kind) => println!("  tail: dropped the last {} bytes (from byte {}): {kind}, no readable message in it", r.tail_bytes, r.tail_offset),
    }
    println!("wrote {} ({} bytes)", out.display(), r.output_bytes);
    Ok(())
}
