//! Small values for the store's tests (unit tests and the migration test).

use heatseek_descriptor::{
    HksParams, PointSet, ShapeSummary, SigmaRule, SignatureParams, Vocabulary, VocabularyParams,
};
use heatseek_mesh::{MeshStats, RepairReport};

use crate::{Encoding, ShapeRecord, SpectrumInfo, VocabularyRecord};

/// A record whose every field depends on `id`, so that mix-ups show.
pub fn record(id: u64) -> ShapeRecord {
    let f = id as f64;
    ShapeRecord {
        id,
        name: format!("shape-{id}"),
        file_name: Some(format!("shape-{id}.obj")),
        format: "obj".into(),
        content_hash: format!("{id:064x}"),
        upload_bytes: 1000 + id,
        upload_kept: true,
        created_ms: 1_700_000_000_000 + id,
        collection: None,
        stats: MeshStats {
            vertices: 100 + id as usize,
            faces: 196 + id as usize,
            components: 1,
            boundary_edges: 0,
            non_manifold_edges: 0,
            area: 12.5 + f,
            bbox_min: [-1.0, -1.0, -f],
            bbox_max: [1.0, 1.0, f],
            diagonal: 3.0 + f,
        },
        repair: RepairReport {
            welded_vertices: id as usize,
            weld_distance: 1e-7,
            ..RepairReport::default()
        },
        spectrum: SpectrumInfo {
            eigenpairs: 200,
            lambda_max: 0.5 + f,
            residual: 1e-12,
            verified: true,
        },
        shape_dna: (0..100)
            .map(|i| (i as f32 + 1.0) * 1e-3 * (id as f32 + 1.0))
            .collect(),
        digest: None,
        resolution: None,
        eigen_attempts: 1,
    }
}

pub fn summary(id: u64) -> ShapeSummary {
    let (s, d, k) = (4, 6, 5);
    ShapeSummary {
        signature: SignatureParams::Hks(HksParams::default()),
        areas: (0..s).map(|i| (i + 1) as f32 / 10.0).collect(),
        descriptors: (0..s * d).map(|i| (i as f32 + id as f32) / 100.0).collect(),
        eigenvalues: (0..k).map(|j| j as f64 * 1e-3).collect(),
        spectral: (0..s * k).map(|i| (i as f32 - id as f32) / 7.0).collect(),
    }
}

pub fn encoding(id: u64, words: usize) -> Encoding {
    Encoding {
        bof: (0..words)
            .map(|i| (i as f32 + id as f32) / words as f32)
            .collect(),
        ssbof: (0..words * (words + 1) / 2)
            .map(|i| (i as f32 * 0.5 + id as f32) / 1000.0)
            .collect(),
    }
}

pub fn vocabulary(version: u32, words: usize) -> VocabularyRecord {
    let d = 6;
    VocabularyRecord {
        version,
        vocabulary: Vocabulary {
            centers: PointSet {
                dim: d,
                data: (0..words * d)
                    .map(|i| i as f64 / 10.0 + version as f64)
                    .collect(),
            },
            sigma: 0.25,
            sigma_rule: SigmaRule::ClusterSize,
            signature: SignatureParams::Hks(HksParams::default()),
            training_points: 5000,
            inertia: 0.01,
        },
        params: VocabularyParams {
            words,
            ..VocabularyParams::default()
        },
        ssbof_time: 1024.0,
        trained_on: 30,
        created_ms: 1_700_000_000_000,
        train_ms: 12.0,
    }
}
