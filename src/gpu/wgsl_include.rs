//! The preprocessing rules of the WGSL sources, shared by the runtime (`shaders.rs`) and by
//! `build.rs` (which generates the Rust side of the shader structs from the expanded sources),
//! so both see exactly the same text. This file is compiled into both, so it uses nothing from
//! the crate. Two rules:
//! - a line `//#include "name"` is replaced by `shaders/name.wgsl`, once per expansion;
//! - lines between `//#if FLAG` and `//#else` / `//#endif` are kept only when the device has
//!   FLAG (the runtime passes the flags of its device, e.g. `subgroups`; `build.rs` none, so
//!   the generated structs come from the plain branch, which must declare the same uniforms).
//!   Blocks nest; a block that is not closed in its file is an error.

/// Append the expansion of `name` with the device flags `flags` to `out`. `lookup` gives the
/// raw text of a file; `seen` holds the files already expanded (each goes in once); `origins`
/// gets `(byte offset in out, file)` at each point where the text starts coming from another
/// file, so a position in the expanded source can be traced back to the file that wrote it.
pub fn expand<'s>(
    name: &str,
    flags: &[&str],
    lookup: &dyn Fn(&str) -> Option<&'s str>,
    out: &mut String,
    seen: &mut Vec<String>,
    origins: &mut Vec<(usize, String)>,
) -> Result<(), String> {
    if seen.iter().any(|s| s == name) {
        return Ok(());
    }
    seen.push(name.to_string());
    let text = lookup(name).ok_or_else(|| format!("no shader named {name:?} in shaders/"))?;
    // per open block: (whether the enclosing text is kept, whether this branch is kept)
    let mut blocks: Vec<(bool, bool)> = Vec::new();
    let keeping = |blocks: &[(bool, bool)]| blocks.last().is_none_or(|&(outer, this)| outer && this);
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        let at = || format!("{name}.wgsl:{}", i + 1);
        if let Some(flag) = t.strip_prefix("//#if ") {
            let outer = keeping(&blocks);
            blocks.push((outer, flags.contains(&flag.trim())));
            continue;
        }
        if t == "//#else" {
            let b = blocks.last_mut().ok_or_else(|| format!("{}: //#else without //#if", at()))?;
            b.1 = !b.1;
            continue;
        }
        if t == "//#endif" {
            blocks.pop().ok_or_else(|| format!("{}: //#endif without //#if", at()))?;
            continue;
        }
        if !keeping(&blocks) {
            continue;
        }
        if let Some(rest) = t.strip_prefix("//#include") {
            let inc = rest.trim().trim_matches('"');
            expand(inc, flags, lookup, out, seen, origins)?;
        } else if t.starts_with("//#") {
            return Err(format!("{}: unknown directive {t:?} (//#include, //#if, //#else, //#endif)", at()));
        } else {
            if origins.last().is_none_or(|(_, f)| f != name) {
                origins.push((out.len(), name.to_string()));
            }
            out.push_str(line);
            out.push('\n');
        }
    }
    if !blocks.is_empty() {
        return Err(format!("{name}.wgsl: {} //#if block(s) not closed", blocks.len()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::expand;

    fn run(files: &[(&'static str, &'static str)], flags: &[&str]) -> Result<String, String> {
        let lookup = |n: &str| files.iter().find(|(f, _)| *f == n).map(|(_, t)| *t);
        let mut out = String::new();
        expand(files[0].0, flags, &lookup, &mut out, &mut Vec::new(), &mut Vec::new()).map(|_| out)
    }

    #[test]
    fn if_blocks_follow_the_flags_and_nest() {
        let src = "a\n//#if x\nb\n//#if y\nc\n//#else\nd\n//#endif\n//#else\ne\n//#endif\nf\n";
        let files = [("m", src)];
        assert_eq!(run(&files, &[]).unwrap(), "a\ne\nf\n");
        assert_eq!(run(&files, &["x"]).unwrap(), "a\nb\nd\nf\n");
        assert_eq!(run(&files, &["x", "y"]).unwrap(), "a\nb\nc\nf\n");
        assert_eq!(run(&files, &["y"]).unwrap(), "a\ne\nf\n");
    }

    #[test]
    fn includes_inside_a_dropped_block_are_not_expanded() {
        let files = [("m", "//#if x\n//#include \"i\"\n//#endif\nz\n"), ("i", "inc\n")];
        assert_eq!(run(&files, &[]).unwrap(), "z\n");
        assert_eq!(run(&files, &["x"]).unwrap(), "inc\nz\n");
    }

    #[test]
    fn unbalanced_blocks_and_unknown_directives_are_errors() {
        assert!(run(&[("m", "//#if x\na\n")], &[]).unwrap_err().contains("not closed"));
        assert!(run(&[("m", "a\n//#endif\n")], &[]).unwrap_err().contains("m.wgsl:2"));
        assert!(run(&[("m", "//#ifdef x\n")], &[]).unwrap_err().contains("unknown directive"));
    }
}
