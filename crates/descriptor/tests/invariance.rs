//! Invariance of the descriptors: rigid motions, vertex permutations and
//! uniform scaling must not change them.

use heatseek_descriptor::{
    encode, heat_kernel_signature, log_heat_kernel_signature, shape_dna, BagOfFeatures, HksParams,
    PointSet, ShapeSummary, SigmaRule, SignatureParams, SpatialBag, Spectrum, SummaryParams,
    Vocabulary, VocabularyParams,
};
use heatseek_mesh::shapes::{icosphere, rotation, transformed};
use heatseek_mesh::Mesh;
use heatseek_spectral::{
    solve_eigen, EigenCount, EigenOptions, LaplaceBeltrami, LaplacianOptions, Method,
};

const A0: f64 = 2e4;

/// An asymmetric blob (no repeated eigenvalues, so no basis ambiguity).
fn blob() -> Mesh {
    let mut m = icosphere(1.0, 3);
    for v in &mut m.vertices {
        let r = 1.0
            + 0.25 * (3.0 * v[0]).sin() * (2.0 * v[1] + 0.5).cos()
            + 0.15 * v[2] * v[2]
            + 0.1 * v[0];
        *v = [v[0] * r * 1.4, v[1] * r, v[2] * r * 0.8];
    }
    m
}

fn spectrum(mesh: &Mesh) -> Spectrum {
    let lb = LaplaceBeltrami::assemble(&mesh.vertices, &mesh.faces, &LaplacianOptions::default())
        .unwrap();
    let opts = EigenOptions {
        count: EigenCount::Fixed(80),
        method: Method::Dense,
        ..EigenOptions::default()
    };
    let (basis, _) = solve_eigen(&lb, &opts).unwrap();
    Spectrum::normalized(
        &basis.eigenvalues,
        basis.eigenvectors.as_ref(),
        &basis.mass,
        Some(A0),
    )
}

struct Described {
    hks: PointSet,
    bof: BagOfFeatures,
    ssbof: SpatialBag,
    dna: Vec<f64>,
}

fn describe(mesh: &Mesh, vocab: &Vocabulary) -> Described {
    let s = spectrum(mesh);
    let hks = heat_kernel_signature(&s, &HksParams::default());
    let (bof, ssbof) = encode(&s, &hks, vocab, 1024.0).unwrap();
    Described {
        dna: shape_dna(&s, 50).unwrap(),
        hks,
        bof,
        ssbof,
    }
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
    let n: f64 = a.iter().map(|x| x.abs()).sum();
    d / n
}

fn vocabulary(mesh: &Mesh) -> Vocabulary {
    let s = spectrum(mesh);
    let hks = heat_kernel_signature(&s, &HksParams::default());
    Vocabulary::train(
        &hks,
        &s.mass,
        SignatureParams::Hks(HksParams::default()),
        &VocabularyParams {
            words: 16,
            // Soft bags: their invariance is continuous, so the tolerances
            // below can be tight.
            sigma_rule: SigmaRule::ClusterSize,
            ..VocabularyParams::default()
        },
    )
    .unwrap()
}

#[test]
fn rigid_motion_and_permutation_change_nothing() {
    let mesh = blob();
    let vocab = vocabulary(&mesh);
    let base = describe(&mesh, &vocab);

    // Rotate, translate, then permute vertices (and faces).
    let moved = transformed(
        &mesh,
        rotation([0.3, -1.0, 0.7], 2.1),
        1.0,
        [5.0, -2.0, 30.0],
    );
    let n = moved.vertices.len();
    let perm: Vec<usize> = (0..n).map(|i| (i * 7919 + 13) % n).collect(); // new i ← old perm[i]
    let mut inverse = vec![0u32; n];
    for (new, &old) in perm.iter().enumerate() {
        inverse[old] = new as u32;
    }
    let mut faces: Vec<[u32; 3]> = moved
        .faces
        .iter()
        .map(|f| f.map(|i| inverse[i as usize]))
        .collect();
    faces.reverse();
    let permuted = Mesh {
        vertices: perm.iter().map(|&old| moved.vertices[old]).collect(),
        faces,
    };
    let other = describe(&permuted, &vocab);

    for (new, &old) in perm.iter().enumerate() {
        let e = rel(other.hks.row(new), base.hks.row(old));
        assert!(e < 1e-9, "HKS of vertex {old}: {e}");
    }
    assert!(rel(&other.bof.0, &base.bof.0) < 1e-9);
    assert!(rel(&other.ssbof.packed, &base.ssbof.packed) < 1e-9);
    assert!(rel(&other.dna, &base.dna) < 1e-9);
}

#[test]
fn uniform_scaling_changes_nothing_after_area_normalization() {
    let mesh = blob();
    let vocab = vocabulary(&mesh);
    let base = describe(&mesh, &vocab);
    for scale in [100.0, 0.01] {
        let scaled = transformed(&mesh, rotation([0.0, 0.0, 1.0], 0.0), scale, [0.0; 3]);
        let other = describe(&scaled, &vocab);
        for x in 0..mesh.vertices.len() {
            assert!(
                rel(other.hks.row(x), base.hks.row(x)) < 1e-6,
                "scale {scale}, vertex {x}"
            );
        }
        assert!(rel(&other.bof.0, &base.bof.0) < 1e-6, "scale {scale}");
        assert!(
            rel(&other.ssbof.packed, &base.ssbof.packed) < 1e-6,
            "scale {scale}"
        );
        assert!(rel(&other.dna, &base.dna) < 1e-6, "scale {scale}");
    }
}

#[test]
fn summary_reencoding_is_close_to_the_exact_bags() {
    let mesh = blob();
    let vocab = vocabulary(&mesh);
    let s = spectrum(&mesh);
    let hks = heat_kernel_signature(&s, &HksParams::default());
    let (bof, ssbof) = encode(&s, &hks, &vocab, 1024.0).unwrap();
    let summary = ShapeSummary::build(
        &s,
        &hks,
        &SignatureParams::Hks(HksParams::default()),
        &SummaryParams::default(),
    )
    .unwrap();
    let (bof2, ssbof2) = summary.encode(&vocab, 1024.0).unwrap();
    let (e_bof, e_ss) = (rel(&bof2.0, &bof.0), rel(&ssbof2.packed, &ssbof.packed));
    assert!(
        e_bof < 0.02 && e_ss < 0.02,
        "summary error BoF {e_bof}, SS-BoF {e_ss}"
    );
    // Total area is preserved exactly by the summary (up to f32).
    let total: f64 = bof2.0.iter().sum();
    assert!((total - A0).abs() / A0 < 1e-6);
}

#[test]
fn spatial_bag_packing_preserves_the_full_l1_distance() {
    let v = 5;
    let a = faer::Mat::from_fn(v, v, |i, j| {
        ((i + 1) * (j + 1)) as f64 + if i == j { 0.5 } else { 0.0 }
    });
    let b = faer::Mat::from_fn(v, v, |i, j| ((i * j) as f64).sqrt());
    let full: f64 = (0..v)
        .flat_map(|i| (0..v).map(move |j| (i, j)))
        .map(|(i, j)| (a[(i, j)] - b[(i, j)]).abs())
        .sum();
    let (pa, pb) = (SpatialBag::from_matrix(&a), SpatialBag::from_matrix(&b));
    assert!((pa.distance(&pb) - full).abs() < 1e-12);
    assert_eq!(pa.get(3, 1), a[(3, 1)]);
    assert_eq!(pa.get(2, 2), a[(2, 2)]);
}

#[test]
fn log_hks_is_eq4_without_the_normalization_and_scale_invariant() {
    let mesh = blob();
    let s = spectrum(&mesh);
    let p = HksParams::default();
    let log = log_heat_kernel_signature(&s, &p);
    let hks = heat_kernel_signature(&s, &p);
    assert_eq!((log.len(), log.dim), (mesh.vertices.len(), p.scales));
    let mut first = Vec::new();
    for x in 0..log.len() {
        let k: Vec<f64> = log.row(x).iter().map(|v| v.exp()).collect();
        let norm = k.iter().map(|v| v * v).sum::<f64>().sqrt();
        let normalized: Vec<f64> = k.iter().map(|v| v / norm).collect();
        assert!(rel(&normalized, hks.row(x)) < 1e-9, "vertex {x}");
        // Heat leaves every point as t grows: K_t(x, x) decreases in t.
        assert!(log.row(x).windows(2).all(|w| w[1] < w[0]), "vertex {x}");
        first.push(log.row(x)[0]);
    }
    // The magnitude eq. 4 removes varies over the shape (the blob's bumps
    // keep more heat than its flanks).
    let (lo, hi) = first
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi - lo > 0.05, "log K_t spread {lo} … {hi}");
    // The area normalization makes it scale invariant.
    let scaled = transformed(&mesh, rotation([0.0, 0.0, 1.0], 0.0), 40.0, [0.0; 3]);
    let other = log_heat_kernel_signature(&spectrum(&scaled), &p);
    for x in 0..log.len() {
        let e = log
            .row(x)
            .iter()
            .zip(other.row(x))
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(e < 1e-6, "vertex {x}: {e}");
    }
}

#[test]
fn hard_words_of_the_log_hks_survive_the_summary() {
    // The default pipeline: log-HKS, hard assignment; re-encoding from the
    // summary (each micro-cluster votes for one word) must stay close to
    // the exact bag of eq. 6.
    let mesh = blob();
    let s = spectrum(&mesh);
    let sig = SignatureParams::default();
    let SignatureParams::LogHks(p) = sig.clone() else {
        panic!("the default signature is the log-HKS, not {sig:?}");
    };
    let log = log_heat_kernel_signature(&s, &p);
    let vocab = Vocabulary::train(
        &log,
        &s.mass,
        sig.clone(),
        &VocabularyParams {
            words: 16,
            sigma_rule: SigmaRule::Hard,
            ..VocabularyParams::default()
        },
    )
    .unwrap();
    assert_eq!(vocab.sigma, 0.0, "hard words");
    let (bof, ssbof) = encode(&s, &log, &vocab, 1024.0).unwrap();
    let summary = ShapeSummary::build(&s, &log, &sig, &SummaryParams::default()).unwrap();
    let (bof2, ssbof2) = summary.encode(&vocab, 1024.0).unwrap();
    let (e_bof, e_ss) = (rel(&bof2.0, &bof.0), rel(&ssbof2.packed, &ssbof.packed));
    assert!(
        e_bof < 0.1 && e_ss < 0.1,
        "summary error BoF {e_bof}, SS-BoF {e_ss}"
    );
}
