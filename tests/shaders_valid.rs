//! Every WGSL file (with its includes expanded) parses and validates with naga, so a broken
//! kernel fails here with its name rather than deep inside a pipeline build; so does the f16
//! variant of every file that has one (`alias Store = f32;`, src/gpu/device_table.rs), and the
//! variant with every device flag (`//#if subgroups` blocks).
use tapvision::gpu::{has_f16_variant, shader_source_for, store_variant, Precision, SHADER_FLAGS};

#[test]
fn every_shader_validates() {
    let mut failures = Vec::new();
    let mut count = 0;
    let mut f16_count = 0;
    for name in tapvision::gpu::shader_names() {
        if name.starts_with("include/") {
            continue; // fragments: validated as part of the files that include them
        }
        let mut variants = Vec::new();
        // the plain source, and with every device flag (`//#if FLAG` blocks)
        let plain = tapvision::gpu::shader_source(name).unwrap();
        let flagged = shader_source_for(name, SHADER_FLAGS).unwrap();
        if flagged != plain {
            variants.push((format!("{name} ({})", SHADER_FLAGS.join(", ")), flagged));
        }
        variants.insert(0, (name.to_string(), plain));
        for (label, src) in variants.clone() {
            if has_f16_variant(&src) {
                f16_count += 1;
                match store_variant(name, src, Precision::F16) {
                    Ok(src) => variants.push((format!("{label} (f16)"), src)),
                    Err(e) => failures.push(format!("{label}: {e}")),
                }
            }
        }
        for (name, src) in variants {
            count += 1;
            validate(&name, &src, &mut failures);
        }
    }
    assert!(count > 0);
    // resample, head, focal, ema and the gpu table's convolutions at least
    assert!(f16_count >= 4, "only {f16_count} shaders have an f16 variant");
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

fn validate(name: &str, src: &str, failures: &mut Vec<String>) {
    match naga::front::wgsl::parse_str(src) {
        Err(e) => failures.push(format!("{name}: {}", e.emit_to_string(src))),
        Ok(module) => {
            let mut v =
                naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all());
            if let Err(e) = v.validate(&module) {
                failures.push(format!("{name}: {}", e.emit_to_string(src)));
            }
        }
    }
}
