//! Memory admission: every job that loads a model (an ingest task, a search
//! by model, an upload check) reserves its estimated peak memory from one
//! budget before it starts, so that the jobs running at once never need
//! more than `server.memory_budget` together, whatever their models.
//!
//! The estimate comes from the upload's size, the only thing known before
//! parsing: a mesh file cannot describe more vertices than its bytes allow,
//! and the loader's peak per vertex is bounded (parse, weld, repair), while
//! the spectral stage works on at most `[pipeline.resolution] max_vertices`
//! vertices whatever the model. A job larger than the whole budget runs
//! alone.

use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A budget of bytes shared by the jobs of one process.
#[derive(Debug)]
pub struct MemoryBudget {
    total: u64,
    used: Mutex<u64>,
    freed: Condvar,
    /// Jobs waiting for memory now.
    waiting: std::sync::atomic::AtomicUsize,
}

/// Memory held by one running job; given back when dropped.
#[derive(Debug)]
pub struct Reservation {
    budget: Arc<MemoryBudget>,
    bytes: u64,
}

impl MemoryBudget {
    /// A budget of `total` bytes (at least 1).
    pub fn new(total: u64) -> Arc<MemoryBudget> {
        Arc::new(MemoryBudget {
            total: total.max(1),
            used: Mutex::new(0),
            freed: Condvar::new(),
            waiting: std::sync::atomic::AtomicUsize::new(0),
        })
    }

    /// The budget in bytes.
    pub fn total(&self) -> u64 {
        self.total
    }

    /// Bytes reserved by running jobs.
    pub fn in_use(&self) -> u64 {
        *self.used.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Jobs waiting for memory now.
    pub fn waiting(&self) -> usize {
        self.waiting.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Reserves `bytes` (clamped to the budget: a job larger than the
    /// budget waits until nothing else runs), waiting at most `wait`;
    /// `None` when it could not be had in time.
    pub fn acquire(self: &Arc<Self>, bytes: u64, wait: Duration) -> Option<Reservation> {
        let want = bytes.min(self.total);
        let deadline = Instant::now().checked_add(wait);
        let mut used = self.used.lock().unwrap_or_else(|e| e.into_inner());
        let counted = *used + want > self.total;
        if counted {
            self.waiting
                .fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
        let uncount = || {
            if counted {
                self.waiting
                    .fetch_sub(1, std::sync::atomic::Ordering::SeqCst);
            }
        };
        while *used + want > self.total {
            let left = match deadline {
                Some(d) => d.saturating_duration_since(Instant::now()),
                None => Duration::from_secs(3600),
            };
            if left.is_zero() {
                uncount();
                return None;
            }
            used = self
                .freed
                .wait_timeout(used, left)
                .unwrap_or_else(|e| e.into_inner())
                .0;
        }
        uncount();
        *used += want;
        Some(Reservation {
            budget: self.clone(),
            bytes: want,
        })
    }
}

impl Reservation {
    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        self.bytes
    }
}

impl Drop for Reservation {
    fn drop(&mut self) {
        let mut used = self.budget.used.lock().unwrap_or_else(|e| e.into_inner());
        *used = used.saturating_sub(self.bytes);
        self.budget.freed.notify_all();
    }
}

/// Peak memory of loading and processing a model of `upload_bytes` bytes.
///
/// Measured: a 2,000,000-vertex ASCII OFF of 160 MB took the server's peak
/// RSS to 1.1 GiB (about 7 times the file). Binary formats describe more
/// vertices per byte (a binary PLY of float positions and int faces: about
/// 38 bytes per vertex against 80 in that OFF), so their peak per byte is
/// about twice as high; 12 × the upload is meant to cover both (the binary
/// case was not measured). The spectral stage at the working resolution adds
/// `spectral_bytes`.
pub fn estimate_job_bytes(upload_bytes: usize, spectral_bytes: u64) -> u64 {
    12 * upload_bytes as u64 + spectral_bytes
}

/// Peak memory of the spectral stage of a working mesh of `vertices`
/// vertices with `k` eigenpairs: the eigenvector block and the Krylov basis
/// (about 3k columns of n doubles), the factor and the signatures, plus a
/// fixed 32 MiB. That is 55 MB at 4,000 vertices and k = 130, where
/// `bench eigen` peaked at 39–48 MB of RSS in all.
pub fn spectral_bytes(vertices: usize, k: usize) -> u64 {
    let n = vertices.max(1) as u64;
    let k = k.max(1) as u64;
    8 * n * (4 * k + 200) + (32 << 20)
}

/// [`estimate_job_bytes`] for an upload of `upload_bytes` under `params`.
pub fn job_estimate(upload_bytes: usize, params: &crate::PipelineParams) -> u64 {
    let n = match params.resolution.max_vertices {
        0 => upload_bytes / 12,
        m => m,
    };
    estimate_job_bytes(upload_bytes, spectral_bytes(n, params.eigenpairs))
}

/// Bytes the loader holds per vertex and per triangle at its peak (the
/// parsed and the repaired mesh, the reorientation's half-edges and edges):
/// a 4,999,696-vertex, 9,999,392-triangle binary PLY peaked at 1.11 GB of
/// RSS in `heatseek inspect`, about 64 B per vertex and 80 B per triangle
/// by that count; rounded up for a glTF's decoded buffers.
pub const LOADER_BYTES_PER_VERTEX: u64 = 96;
/// See [`LOADER_BYTES_PER_VERTEX`].
pub const LOADER_BYTES_PER_TRIANGLE: u64 = 96;

/// [`job_estimate`] of one model, also from the geometry it declares: a
/// glTF's bytes do not bound its vertices (a Draco or meshoptimizer stream
/// decodes to ten times its size or more, one mesh placed by many nodes is
/// copied per placement), so its accessor counts and placements
/// ([`heatseek_mesh::declared_size`], clamped to the load limits, which
/// the loader enforces) give the estimate when they give more.
pub fn job_estimate_of(
    input: &heatseek_mesh::Input<'_>,
    limits: &heatseek_mesh::LoadOptions,
    params: &crate::PipelineParams,
) -> u64 {
    let by_bytes = job_estimate(input.bytes.len(), params);
    let Some(d) = heatseek_mesh::declared_size(input) else {
        return by_bytes;
    };
    let vertices = d.vertices.min(limits.max_vertices as u64);
    let triangles = d.triangles.min(limits.max_faces as u64);
    let working = match params.resolution.max_vertices {
        0 => vertices as usize,
        m => m.min(vertices as usize).max(params.resolution.min_vertices),
    };
    let declared = LOADER_BYTES_PER_VERTEX * vertices
        + LOADER_BYTES_PER_TRIANGLE * triangles
        + spectral_bytes(working, params.eigenpairs);
    by_bytes.max(declared)
}

/// Admits one upload for ingest: parses, repairs and digests it (the first
/// stage of its task, [`crate::load_model`]) and checks that its working
/// mesh is large enough for a spectrum ([`crate::check_model`]), so that an
/// unusable model is refused with the loader's reason before it is
/// acknowledged. The server calls it for every upload; the loaded model can
/// travel to this process's worker ([`AdmittedModels`]) instead of being
/// parsed again.
pub fn admit(
    input: &heatseek_mesh::Input<'_>,
    mesh: &heatseek_mesh::LoadOptions,
    params: &crate::PipelineParams,
) -> Result<crate::Loaded, crate::PipelineError> {
    let model = crate::load_model(input, mesh)?;
    crate::check_model(&model.loaded, params)?;
    Ok(model)
}

/// The key of an admitted model: its upload's content hash, and what the
/// parse depends on beside the bytes (the format asked for, and the name
/// the loader reads the extension from: the file name, else the shape's).
pub fn admitted_key(
    hash: &str,
    format: Option<&str>,
    file_name: Option<&str>,
    name: &str,
) -> String {
    format!(
        "{hash}\n{}\n{}",
        format.unwrap_or(""),
        file_name.unwrap_or(name)
    )
}

/// Models admitted by this process and waiting for its worker, by
/// [`admitted_key`]: a task whose model is here skips parsing and repair. At
/// most [`AdmittedModels::MAX`] models and [`AdmittedModels::MAX_BYTES`]
/// of meshes are kept, the oldest dropped first (its task parses again);
/// a task taken by another process leaves its model here until then.
#[derive(Default)]
pub struct AdmittedModels {
    models: std::sync::Mutex<std::collections::VecDeque<(String, crate::Loaded, u64)>>,
}

impl AdmittedModels {
    pub const MAX: usize = 32;
    pub const MAX_BYTES: u64 = 256 << 20;

    /// Keeps `model` (admitted from the upload of [`admitted_key`] `key`).
    pub fn put(&self, key: String, model: crate::Loaded) {
        let m = &model.loaded.mesh;
        let bytes = 24 * m.vertices.len() as u64 + 12 * m.faces.len() as u64;
        if bytes > Self::MAX_BYTES {
            return;
        }
        let mut q = self.models.lock().unwrap_or_else(|e| e.into_inner());
        q.push_back((key, model, bytes));
        while q.len() > Self::MAX || q.iter().map(|e| e.2).sum::<u64>() > Self::MAX_BYTES {
            q.pop_front();
        }
    }

    /// The model admitted as `key`, if still kept.
    pub fn take(&self, key: &str) -> Option<crate::Loaded> {
        let mut q = self.models.lock().unwrap_or_else(|e| e.into_inner());
        let i = q.iter().position(|e| e.0 == key)?;
        q.remove(i).map(|e| e.1)
    }

    /// Models kept now.
    pub fn len(&self) -> usize {
        self.models.lock().unwrap_or_else(|e| e.into_inner()).len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reservations_never_exceed_the_budget_and_are_given_back() {
        let b = MemoryBudget::new(100);
        let r1 = b.acquire(60, Duration::ZERO).unwrap();
        assert_eq!(b.in_use(), 60);
        assert!(b.acquire(50, Duration::from_millis(20)).is_none());
        let r2 = b.acquire(40, Duration::ZERO).unwrap();
        assert_eq!(b.in_use(), 100);
        drop(r1);
        assert_eq!(b.in_use(), 40);
        // larger than the budget: clamped, so it runs once alone
        assert!(b.acquire(1000, Duration::from_millis(10)).is_none());
        drop(r2);
        let big = b.acquire(1000, Duration::ZERO).unwrap();
        assert_eq!(big.bytes(), 100);
    }

    #[test]
    fn a_compressed_or_instanced_gltf_is_estimated_by_what_it_declares() {
        let params = crate::PipelineParams::default();
        let limits = heatseek_mesh::LoadOptions::default();
        // a few hundred bytes of JSON: one Draco primitive declaring 3M
        // vertices and 6M triangles, placed by two nodes
        let gltf = br#"{"asset": {"version": "2.0"}, "scene": 0,
            "scenes": [{"nodes": [0, 1]}], "nodes": [{"mesh": 0}, {"mesh": 0}],
            "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1,
              "extensions": {"KHR_draco_mesh_compression": {"bufferView": 0, "attributes": {"POSITION": 0}}}}]}],
            "accessors": [{"count": 3000000, "type": "VEC3", "componentType": 5126},
                          {"count": 18000000, "type": "SCALAR", "componentType": 5125}]}"#;
        let input = heatseek_mesh::Input::bytes(gltf).named("scene.gltf");
        let by_bytes = job_estimate(gltf.len(), &params);
        let declared = job_estimate_of(&input, &limits, &params);
        // two placements: 6M vertices, clamped to the 5M limit; 12M
        // triangles, clamped to 10M
        let want = LOADER_BYTES_PER_VERTEX * 5_000_000
            + LOADER_BYTES_PER_TRIANGLE * 10_000_000
            + spectral_bytes(params.resolution.max_vertices, params.eigenpairs);
        assert_eq!(declared, want);
        assert!(declared > 20 * by_bytes, "{declared} against {by_bytes}");
        // other formats: their bytes bound them
        let obj = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
        let input = heatseek_mesh::Input::bytes(obj).named("t.obj");
        assert_eq!(
            job_estimate_of(&input, &limits, &params),
            job_estimate(obj.len(), &params)
        );
    }

    #[test]
    fn a_waiting_job_starts_when_memory_is_freed() {
        let b = MemoryBudget::new(10);
        let r = b.acquire(10, Duration::ZERO).unwrap();
        let b2 = b.clone();
        let t =
            std::thread::spawn(move || b2.acquire(5, Duration::from_secs(60)).map(|r| r.bytes()));
        // The second job is waiting (not yet given memory) before the first
        // frees its share.
        while b.waiting() == 0 {
            std::thread::yield_now();
        }
        assert_eq!(b.in_use(), 10);
        drop(r);
        assert_eq!(t.join().unwrap(), Some(5));
        assert_eq!((b.in_use(), b.waiting()), (0, 0));
    }
}
