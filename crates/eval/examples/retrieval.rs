//! Quick retrieval check on a folder of pose classes (until the evaluation
//! harness exists): every shape of a pose class is a query against all other
//! shapes (other poses and the negatives); reports leave-one-out
//! nearest-neighbour accuracy, mean average precision, and the median L1
//! distance between poses of one class against between classes.
//!
//! ```text
//! cargo run --release -p heatseek-eval --example retrieval -- DATA_DIR [options]
//!   DATA_DIR holds CLASSES.tsv, poses/<class>/*, negatives/*
//!   --k 200 --bc neumann|dirichlet --mass lumped|voronoi --a0 2e4
//!   --signature hks|sihks|wks --words 48 --sigma cluster|center|hard
//!   --t 1024 (SS-BoF time; a comma list runs several) --cache DIR --threads 2
//!   --idt (intrinsic Delaunay Laplacian)
//! ```
//! Eigenbases are cached (raw f64) per mesh and boundary condition, so that
//! descriptor variants rerun in seconds.

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::time::Instant;

use faer::Mat;
use heatseek_descriptor::{
    encode, shape_dna, shape_dna_distance, signature, HksParams, PointSet, ShapeSummary,
    SiHksParams, SigmaRule, SignatureParams, Spectrum, SummaryParams, Vocabulary, VocabularyParams,
    WksParams,
};
use heatseek_eval::{ranking_scores, Roc};
use heatseek_spectral::{
    solve_eigen, BoundaryCondition, EigenCount, EigenOptions, LaplaceBeltrami, LaplacianOptions,
    MassKind,
};

struct Args {
    data: PathBuf,
    k: usize,
    bc: String,
    mass: String,
    a0: f64,
    signature: String,
    words: usize,
    sigma: String,
    times: Vec<f64>,
    cache: PathBuf,
    threads: usize,
    idt: bool,
}

fn parse_args() -> Args {
    let mut a = Args {
        data: PathBuf::from("../shared/data"),
        k: 200,
        bc: "neumann".into(),
        mass: "lumped".into(),
        a0: 2e4,
        signature: "hks".into(),
        words: 48,
        sigma: "cluster".into(),
        times: vec![1024.0],
        cache: PathBuf::from("/tmp/heatseek-eigen-cache"),
        threads: 2,
        idt: false,
    };
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let mut i = 0;
    while i < argv.len() {
        let v = argv.get(i + 1).cloned().unwrap_or_default();
        match argv[i].as_str() {
            "--k" => a.k = v.parse().expect("--k"),
            "--bc" => a.bc = v,
            "--mass" => a.mass = v,
            "--a0" => a.a0 = v.parse().expect("--a0"),
            "--signature" => a.signature = v,
            "--words" => a.words = v.parse().expect("--words"),
            "--sigma" => a.sigma = v,
            "--t" => a.times = v.split(',').map(|t| t.parse().expect("--t")).collect(),
            "--cache" => a.cache = PathBuf::from(v),
            "--threads" => a.threads = v.parse().expect("--threads"),
            "--idt" => {
                a.idt = true;
                i += 1;
                continue;
            }
            other if !other.starts_with("--") => {
                a.data = PathBuf::from(other);
                i += 1;
                continue;
            }
            other => panic!("unknown option {other}"),
        }
        i += 2;
    }
    a
}

struct Shape {
    name: String,
    class: String,
    pose: bool,
    spectrum: Spectrum,
}

fn main() {
    let args = parse_args();
    let classes = std::fs::read_to_string(args.data.join("CLASSES.tsv")).expect("CLASSES.tsv");
    let mut files: Vec<(String, bool, PathBuf)> = Vec::new();
    for line in classes.lines().skip(1) {
        let cols: Vec<&str> = line.split('\t').collect();
        let (class, role, names) = (cols[0], cols[1], cols[cols.len() - 1]);
        let dir = if role == "pose" {
            args.data.join("poses").join(class)
        } else {
            args.data.join("negatives")
        };
        for n in names.split_whitespace() {
            files.push((class.to_string(), role == "pose", dir.join(n)));
        }
    }
    std::fs::create_dir_all(&args.cache).ok();
    let mut shapes = Vec::new();
    let t_all = Instant::now();
    for (class, pose, path) in &files {
        let (evals, evecs, mass) = eigenbasis(path, &args);
        let spectrum = Spectrum::normalized(&evals, evecs.as_ref(), &mass, Some(args.a0));
        shapes.push(Shape {
            name: path.file_name().unwrap().to_string_lossy().into_owned(),
            class: class.clone(),
            pose: *pose,
            spectrum,
        });
    }
    eprintln!(
        "{} eigenbases in {:.1} s",
        shapes.len(),
        t_all.elapsed().as_secs_f64()
    );

    // Scale normalization report.
    println!("## A0 = {}: spectra of a few shapes", args.a0);
    println!(
        "| shape | n | λ1 | λ{} | pairs with e^(−λ·{}) > 1e-12 |",
        args.k,
        HksParams::default().t0
    );
    for s in shapes.iter().filter(|s| {
        [
            "cat0.off",
            "david0.off",
            "camel-gallop-01.off",
            "elephant-poses-1.obj",
            "horse-poses-1.obj",
            "libigl_bunny.off",
        ]
        .contains(&s.name.as_str())
    }) {
        let z = s.spectrum.zero_eigenvalues();
        println!(
            "| {} | {} | {:.3e} | {:.3e} | {} |",
            s.name,
            s.spectrum.len(),
            s.spectrum.eigenvalues[z],
            s.spectrum.eigenvalues[s.spectrum.eigenvalues.len() - 1],
            s.spectrum.pairs_above(HksParams::default().t0, 1e-12)
        );
    }

    let sig = match args.signature.as_str() {
        "hks" => SignatureParams::Hks(HksParams::default()),
        "sihks" => SignatureParams::SiHks(SiHksParams::default()),
        "wks" => SignatureParams::Wks(WksParams::default()),
        other => panic!("unknown signature {other}"),
    };
    let t_sig = Instant::now();
    let descriptors: Vec<PointSet> = shapes
        .iter()
        .map(|s| signature(&s.spectrum, &sig))
        .collect();
    eprintln!("signatures in {:.2} s", t_sig.elapsed().as_secs_f64());

    // Vocabulary from every shape, each weighted by its area share.
    let mut pool = PointSet::new(sig.dim());
    let mut weights = Vec::new();
    for (s, d) in shapes.iter().zip(&descriptors) {
        let area = s.spectrum.area();
        for x in 0..s.spectrum.len() {
            if s.spectrum.valid[x] {
                pool.push(d.row(x));
                weights.push(s.spectrum.mass[x] / area);
            }
        }
    }
    let rule = match args.sigma.as_str() {
        "cluster" => SigmaRule::ClusterSize,
        "center" => SigmaRule::CenterDistance,
        "hard" => SigmaRule::Hard,
        other => panic!("unknown sigma rule {other}"),
    };
    let t_voc = Instant::now();
    let vocab = Vocabulary::train(
        &pool,
        &weights,
        sig.clone(),
        &VocabularyParams {
            words: args.words,
            sigma_rule: rule,
            ..VocabularyParams::default()
        },
    )
    .expect("vocabulary");
    eprintln!(
        "vocabulary of {} words from {} points in {:.2} s, σ = {:.4}",
        vocab.words(),
        vocab.training_points,
        t_voc.elapsed().as_secs_f64(),
        vocab.sigma
    );
    // How peaked the soft assignment is.
    let mut theta = vec![0.0; vocab.words()];
    let (mut sum_max, mut count) = (0.0, 0usize);
    for d in &descriptors {
        for x in (0..d.len()).step_by(7) {
            vocab.soft_assign(d.row(x), &mut theta);
            sum_max += theta.iter().cloned().fold(0.0, f64::max);
            count += 1;
        }
    }
    println!(
        "\nσ rule {:?}: σ = {:.4}, mean largest θ = {:.3} (uniform: {:.3})",
        rule,
        vocab.sigma,
        sum_max / count as f64,
        1.0 / vocab.words() as f64
    );

    for &t in &args.times {
        let mut bofs = Vec::new();
        let mut ssbofs = Vec::new();
        let mut err_bof = Vec::new();
        let mut err_ss = Vec::new();
        for (s, d) in shapes.iter().zip(&descriptors) {
            let (b, f) = encode(&s.spectrum, d, &vocab, t).expect("encode");
            // The compact summary's re-encoding against the exact bags.
            let summary = ShapeSummary::build(&s.spectrum, d, &sig, &SummaryParams::default())
                .expect("summary");
            let (b2, f2) = summary.encode(&vocab, t).expect("summary encode");
            err_bof.push(rel(&b2.0, &b.0));
            err_ss.push(rel(&f2.packed, &f.packed));
            bofs.push(b);
            ssbofs.push(f);
        }
        println!(
            "\nt = {t}: summary re-encoding error (relative L1), median / max: BoF {:.4} / {:.4}, SS-BoF {:.4} / {:.4}",
            median(&mut err_bof.clone()),
            err_bof.iter().cloned().fold(0.0, f64::max),
            median(&mut err_ss.clone()),
            err_ss.iter().cloned().fold(0.0, f64::max)
        );
        let n = shapes.len();
        let dist = |f: &dyn Fn(usize, usize) -> f64| -> Vec<Vec<f64>> {
            (0..n).map(|i| (0..n).map(|j| f(i, j)).collect()).collect()
        };
        let d_bof = dist(&|i, j| bofs[i].distance(&bofs[j]));
        let d_ss = dist(&|i, j| ssbofs[i].distance(&ssbofs[j]));
        report("BoF", &shapes, &d_bof);
        report(&format!("SS-BoF (t = {t})"), &shapes, &d_ss);
    }
    let dnas: Vec<Vec<f64>> = shapes
        .iter()
        .map(|s| shape_dna(&s.spectrum, 100).expect("dna"))
        .collect();
    let n = shapes.len();
    let d_dna: Vec<Vec<f64>> = (0..n)
        .map(|i| {
            (0..n)
                .map(|j| shape_dna_distance(&dnas[i], &dnas[j]))
                .collect()
        })
        .collect();
    report("Shape DNA", &shapes, &d_dna);

    // Throughput after the eigenbasis: the largest mesh.
    let (big, _) = shapes
        .iter()
        .enumerate()
        .max_by_key(|(_, s)| s.spectrum.len())
        .unwrap();
    let s = &shapes[big];
    let reps = 3;
    let start = Instant::now();
    for _ in 0..reps {
        let d = signature(&s.spectrum, &sig);
        let _ = encode(&s.spectrum, &d, &vocab, args.times[0]).unwrap();
    }
    let per = start.elapsed().as_secs_f64() / reps as f64;
    let start = Instant::now();
    let d = signature(&s.spectrum, &sig);
    let _ = ShapeSummary::build(&s.spectrum, &d, &sig, &SummaryParams::default()).unwrap();
    println!(
        "\nthroughput on {} ({} vertices, k = {}): signature + soft assignment + BoF + SS-BoF {:.3} s; + summary {:.3} s",
        s.name,
        s.spectrum.len(),
        s.spectrum.eigenvalues.len(),
        per,
        start.elapsed().as_secs_f64()
    );
}

fn rel(a: &[f64], b: &[f64]) -> f64 {
    let d: f64 = a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum();
    d / b
        .iter()
        .map(|x| x.abs())
        .sum::<f64>()
        .max(f64::MIN_POSITIVE)
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        0.0
    } else {
        v[v.len() / 2]
    }
}

/// NN, mAP, first tier (heatseek-eval's ranking scores) and EER, FPR at
/// FNR = 1% (its ROC) over the pose queries; median distances within and
/// between classes.
fn report(method: &str, shapes: &[Shape], d: &[Vec<f64>]) {
    let n = shapes.len();
    let mut lists: Vec<Vec<bool>> = Vec::new();
    let (mut within, mut between) = (Vec::new(), Vec::new());
    let mut per_class: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    for q in (0..n).filter(|&q| shapes[q].pose) {
        let mut order: Vec<usize> = (0..n).filter(|&j| j != q).collect();
        order.sort_by(|&a, &b| d[q][a].total_cmp(&d[q][b]));
        let list: Vec<bool> = order
            .iter()
            .map(|&j| shapes[j].class == shapes[q].class)
            .collect();
        let e = per_class.entry(&shapes[q].class).or_default();
        e.0 += list[0] as usize;
        e.1 += 1;
        lists.push(list);
        for (j, &dist) in d[q].iter().enumerate() {
            if j != q {
                if shapes[j].class == shapes[q].class {
                    within.push(dist);
                } else {
                    between.push(dist);
                }
            }
        }
    }
    let scores = ranking_scores(lists.iter().map(|l| l.as_slice()));
    let roc = Roc::new(within.clone(), between.clone());
    let (mw, mb) = (median(&mut within), median(&mut between));
    println!(
        "{method}: NN {:.3}, mAP {:.3}, FT {:.3}, EER {:.2}%, FPR@FNR=1% {:.2}% over {} queries; median distance same class {:.4e}, other class {:.4e} (ratio {:.2})",
        scores.nearest_neighbour,
        scores.map,
        scores.first_tier,
        100.0 * roc.eer(),
        100.0 * roc.fpr_at_fnr(0.01),
        scores.queries,
        mw,
        mb,
        mw / mb
    );
    if std::env::var_os("RETRIEVAL_MATRIX").is_some() {
        // Class-by-class summary of the distance matrix: median distance
        // between two poses of the class, and to the shapes of every other
        // class (the nearest such class named).
        println!(
            "  | class | poses | median within | median to others | nearest other class (median) |"
        );
        let classes: std::collections::BTreeSet<&str> = shapes
            .iter()
            .filter(|s| s.pose)
            .map(|s| s.class.as_str())
            .collect();
        for c in classes {
            let members: Vec<usize> = (0..n).filter(|&i| shapes[i].class == c).collect();
            let mut w = Vec::new();
            let mut o = Vec::new();
            let mut by_class: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
            for &i in &members {
                for j in 0..n {
                    if i == j {
                        continue;
                    }
                    if shapes[j].class == c {
                        w.push(d[i][j]);
                    } else {
                        o.push(d[i][j]);
                        by_class.entry(&shapes[j].class).or_default().push(d[i][j]);
                    }
                }
            }
            let (near, near_d) = by_class
                .iter_mut()
                .map(|(k, v)| (*k, median(v)))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap_or(("-", 0.0));
            println!(
                "  | {c} | {} | {:.3e} | {:.3e} | {near} ({near_d:.3e}) |",
                members.len(),
                median(&mut w),
                median(&mut o)
            );
        }
    }
    let worst: Vec<String> = per_class
        .iter()
        .filter(|(_, (h, t))| h < t)
        .map(|(c, (h, t))| format!("{c} {h}/{t}"))
        .collect();
    if !worst.is_empty() {
        println!("  classes with NN misses: {}", worst.join(", "));
    }
}

/// The k smallest eigenpairs of a mesh file, computed once and cached.
fn eigenbasis(path: &Path, args: &Args) -> (Vec<f64>, Mat<f64>, Vec<f64>) {
    let key = format!(
        "{}-{}-{}-{}{}.bin",
        path.display().to_string().replace('/', "_"),
        args.bc,
        args.mass,
        args.k,
        if args.idt { "-idt" } else { "" }
    );
    let cache = args.cache.join(key);
    if let Ok(mut f) = std::fs::File::open(&cache) {
        let mut buf = Vec::new();
        f.read_to_end(&mut buf).unwrap();
        let words: Vec<f64> = buf
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let (n, k) = (words[0] as usize, words[1] as usize);
        let evals = words[2..2 + k].to_vec();
        let evecs = Mat::from_fn(n, k, |i, j| words[2 + k + j * n + i]);
        let mass = words[2 + k + n * k..2 + k + n * k + n].to_vec();
        return (evals, evecs, mass);
    }
    let loaded =
        heatseek_mesh::load_path(path, &heatseek_mesh::LoadOptions::default()).expect("load");
    let opts = LaplacianOptions {
        boundary: if args.bc == "dirichlet" {
            BoundaryCondition::Dirichlet
        } else {
            BoundaryCondition::Neumann
        },
        mass: if args.mass == "voronoi" {
            MassKind::Voronoi
        } else {
            MassKind::Lumped
        },
        intrinsic_delaunay: args.idt,
        ..LaplacianOptions::default()
    };
    let t = Instant::now();
    let lb = LaplaceBeltrami::assemble(&loaded.mesh.vertices, &loaded.mesh.faces, &opts)
        .expect("assemble");
    let (basis, report) = solve_eigen(
        &lb,
        &EigenOptions {
            count: EigenCount::Fixed(args.k),
            threads: args.threads,
            ..EigenOptions::default()
        },
    )
    .expect("eigen");
    eprintln!(
        "{}: n = {}, {:.2} s, verified {}",
        path.display(),
        report.n_vertices,
        t.elapsed().as_secs_f64(),
        report.verified
    );
    let (n, k) = (basis.eigenvectors.nrows(), basis.eigenvectors.ncols());
    let mut out = Vec::with_capacity(8 * (2 + k + n * k + n));
    for v in [n as f64, k as f64] {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for v in &basis.eigenvalues {
        out.extend_from_slice(&v.to_le_bytes());
    }
    for j in 0..k {
        for i in 0..n {
            out.extend_from_slice(&basis.eigenvectors[(i, j)].to_le_bytes());
        }
    }
    for v in &basis.mass {
        out.extend_from_slice(&v.to_le_bytes());
    }
    std::fs::File::create(&cache)
        .and_then(|mut f| f.write_all(&out))
        .ok();
    (basis.eigenvalues, basis.eigenvectors, basis.mass)
}
