//! `tramline params`: the parameter list of `tramline run`, from core's table of tunables.

use std::fmt::Write as _;

use anyhow::Context as _;

use crate::cli::ParamsArgs;
use tramline_bridge::mavlink::params::{PARAMS, markdown_table, with_docs_table};
use tramline_core::tunables;

/// Runs `tramline params`.
///
/// # Errors
///
/// The page given to `--docs` cannot be read, has no generated section, or cannot be written.
pub fn main(a: &ParamsArgs) -> anyhow::Result<()> {
    if let Some(path) = &a.docs {
        let page =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let next = with_docs_table(&page).with_context(|| format!("{}", path.display()))?;
        if next == page {
            println!("{}: the parameter table is up to date", path.display());
        } else {
            tramline_bridge::persist::write_atomic(path, next.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
            println!("{}: parameter table rewritten", path.display());
        }
        return Ok(());
    }
    if a.markdown {
        print!("{}", markdown_table());
        return Ok(());
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:<16} {:<6} {:>10} {:>6}  what",
        "name", "type", "default", "unit"
    );
    for d in &PARAMS {
        let t = d.tunable;
        let _ = writeln!(
            s,
            "{:<16} {:<6} {:>10} {:>6}  {} [{} … {}]",
            d.name,
            d.kind.name(),
            t.default as f32,
            tunables::unit_symbol(t.unit).unwrap_or(""),
            t.describe(),
            d.min,
            d.max
        );
    }
    print!("{s}");
    Ok(())
}
