//! One surface, one treatment, one spectrum, whatever its tessellation: the
//! same model (a box with a hole, a seam cut open by 1e-4 of its size and
//! a bead touching it in one vertex) at 800 to 160k vertices, on both sides
//! of every threshold of the working resolution (refined below
//! `min_vertices` = 1000, left alone inside the band, collapsed above
//! `max_vertices` = 4000, clustered first above 32 × that = 128k), is
//! split, welded and capped alike, its bead joined to the box, and its low
//! spectrum and its signatures agree within the tolerances stated below. (The same model at
//! 2.6M vertices is `cargo run --release -p heatseek-ingest --example
//! resolution_ladder`, reported in docs/studies.)

use heatseek_ingest::{process, PipelineParams, Processed};
use heatseek_mesh::shapes::ladder_model;
use heatseek_mesh::{write, Input, LoadOptions, Mesh};

/// λ2..λ10 (area-normalized) within this relative change of the finest
/// mesh's (measured: at most 0.010, at 800 vertices refined).
const SPECTRUM_TOLERANCE: f64 = 0.02;
/// λ1 is the bead's own mode, set by the conductance of its junction: two
/// bridge triangles of the working edge length, or the vertex the
/// clustering of a very fine mesh lets the two share. That width follows
/// the working resolution, so λ1 does too (measured: up to 0.11 between a
/// working mesh of 1,600 and one of 4,000 vertices).
const BEAD_MODE_TOLERANCE: f64 = 0.15;
/// The area-weighted mean signature within this relative L1 change
/// (measured: at most 0.0006).
const SIGNATURE_TOLERANCE: f64 = 0.005;

fn processed(m: &Mesh) -> Processed {
    let bytes = write::off(m);
    process(
        &Input::bytes(&bytes).named("ladder.off"),
        &LoadOptions::default(),
        &PipelineParams {
            thumbnail_size: 0,
            ..PipelineParams::default()
        },
    )
    .expect("the ladder model is processed")
}

#[test]
fn one_surface_gets_one_treatment_and_one_spectrum_at_every_resolution() {
    let ladder: Vec<(usize, Processed)> = [10usize, 20, 40, 60, 170, 200]
        .into_iter()
        .map(|n| (n, processed(&ladder_model(n))))
        .collect();
    let (_, finest) = ladder.last().expect("a rung");
    let reference_signature = finest.summary.mean_signature();
    let mut seen = std::collections::BTreeSet::new();
    let mut failed = Vec::new();
    for (s, p) in &ladder {
        let r = &p.resolution;
        let base = r.action.split('+').next().unwrap_or("").to_string();
        seen.insert(base.clone());
        eprintln!(
            "n = {s}: {} → {} vertices, {} ({} welded), λ·A {:?}",
            r.vertices_before,
            r.vertices_after,
            r.action,
            r.gap_vertices_welded,
            &p.spectrum.eigenvalues[1..11]
                .iter()
                .map(|l| (l * 1e4).round() / 1e4)
                .collect::<Vec<_>>()
        );
        // the same treatment: the pinch split, the seam welded, the hole
        // capped, the bead joined to the box (by a bridge, or by the
        // clustering of a very fine mesh)
        for step in ["+split", "+filled"] {
            assert!(
                r.action.contains(step),
                "n = {s}: {step} missing in {}",
                r.action
            );
        }
        assert!(
            r.action.contains("+bridged") || base == "simplified_clustered",
            "n = {s}: the bead was not joined ({})",
            r.action
        );
        assert!(r.gap_vertices_welded > 0, "n = {s}: the seam stayed open");
        assert_eq!(r.components_after, 1, "n = {s}");
        assert!(p.spectrum_info.verified);
        let relative = |j: usize| {
            let (a, b) = (p.spectrum.eigenvalues[j], finest.spectrum.eigenvalues[j]);
            (a - b).abs() / b
        };
        let bead = relative(1);
        let change = (2..=10).map(relative).fold(0.0, f64::max);
        let sig = p.summary.mean_signature();
        let l1: f64 = sig
            .iter()
            .zip(&reference_signature)
            .map(|(a, b)| (a - b).abs())
            .sum::<f64>()
            / reference_signature.iter().map(|b| b.abs()).sum::<f64>();
        eprintln!(
            "    λ1 change {bead:.4}, λ2..λ10 change {change:.4}, mean signature change {l1:.4}"
        );
        if change > SPECTRUM_TOLERANCE || bead > BEAD_MODE_TOLERANCE || l1 > SIGNATURE_TOLERANCE {
            failed.push(format!(
                "n = {s}: λ1 change {bead}, λ2..λ10 change {change}, signature change {l1}"
            ));
        }
    }
    assert!(failed.is_empty(), "{failed:#?}");
    // every side of every threshold was on the ladder
    for action in ["refined", "none", "simplified", "simplified_clustered"] {
        assert!(seen.contains(action), "no rung was {action}: {seen:?}");
    }
}
