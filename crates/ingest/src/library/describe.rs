//! Extrinsic descriptors for shapes stored before heatseek computed them
//! (or under another descriptor kind): recomputed from their kept uploads
//! in the background while searches answer, one model at a time, each
//! written to the store ([`heatseek_store::Store::put_extrinsic`], which on
//! a shared store tells every query node) and taken into the index at once.
//! A shape whose upload was not kept cannot be described again: it is
//! counted, left out of `method=extrinsic`, and not tried twice.

use std::collections::HashSet;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use heatseek_mesh::{Format, Input, LoadOptions};
use heatseek_store::ShapeId;
use serde::Serialize;

use super::types::LibraryError;
use super::Library;
use crate::pipeline::{extrinsic_descriptor, load_model};

/// Where the recompute of missing extrinsic descriptors stands.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct DescribeProgress {
    /// Shapes held with a descriptor of this build's kind.
    pub described: usize,
    /// Shapes still to be described from their kept upload.
    pub pending: usize,
    /// Shapes that cannot be (upload not kept, or no surface to describe).
    pub undescribable: usize,
}

/// The shapes [`Library::describe_step`] gave up on (per process).
#[derive(Default)]
pub(crate) struct Undescribable(Mutex<HashSet<ShapeId>>);

impl Library {
    /// How many shapes have, lack and cannot get an extrinsic descriptor.
    pub fn describe_progress(&self) -> DescribeProgress {
        let given_up = self
            .undescribable
            .0
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        let s = self.read();
        if !self.indexes {
            return DescribeProgress::default();
        }
        // (from the few given up, not the whole library: /health asks)
        let described = s.extrinsic.len();
        let undescribable = given_up
            .iter()
            .filter(|id| s.shapes.contains_key(id) && s.extrinsic.get(**id).is_none())
            .count();
        DescribeProgress {
            described,
            pending: s.shapes.len() - described - undescribable,
            undescribable,
        }
    }

    /// Describes up to `max` shapes that lack a descriptor; returns how many
    /// it described. A store error ends the step (the shapes stay pending).
    pub fn describe_step(&self, max: usize, load: &LoadOptions) -> Result<usize, LibraryError> {
        if !self.indexes {
            return Ok(0);
        }
        let todo: Vec<ShapeId> = {
            let given_up = self
                .undescribable
                .0
                .lock()
                .unwrap_or_else(|e| e.into_inner());
            let s = self.read();
            s.shapes
                .keys()
                .filter(|id| s.extrinsic.get(**id).is_none() && !given_up.contains(id))
                .take(max)
                .copied()
                .collect()
        };
        let mut described = 0;
        for id in todo {
            let Some(record) = self.store.shape(id)? else {
                continue; // deleted meanwhile
            };
            let upload = if record.upload_kept {
                self.store.upload(&record.content_hash)?
            } else {
                None
            };
            let descriptor = upload.and_then(|bytes| {
                let input = Input {
                    bytes: &bytes,
                    name: record.file_name.as_deref().or(Some(record.name.as_str())),
                    format: record.format.parse::<Format>().ok(),
                    folder: None,
                };
                load_model(&input, load)
                    .ok()
                    .and_then(|m| extrinsic_descriptor(&m.loaded.mesh))
            });
            let Some(descriptor) = descriptor else {
                self.undescribable
                    .0
                    .lock()
                    .unwrap_or_else(|e| e.into_inner())
                    .insert(id);
                continue;
            };
            match self.store.put_extrinsic(id, &descriptor) {
                Ok(()) => {}
                Err(heatseek_store::StoreError::NotFound(_)) => continue,
                Err(e) => return Err(e.into()),
            }
            let _w = self.lock_writer();
            let mut s = self.write();
            if let Some(tag) = s.shapes.get(&id).map(|e| e.tag) {
                s.extrinsic.remove(id);
                s.insert_extrinsic(id, tag, &descriptor)?;
                described += 1;
            }
        }
        Ok(described)
    }
}

/// Starts the thread that describes a served library's shapes that lack
/// an extrinsic descriptor (see the module); it ends when none is pending
/// or the library is dropped, and waits and tries again after a store
/// error.
pub fn spawn_describer(
    library: &Arc<Library>,
    load: LoadOptions,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    let weak = Arc::downgrade(library);
    std::thread::Builder::new()
        .name("describe".into())
        .spawn(move || {
            let started = Instant::now();
            let mut last_log = Instant::now();
            loop {
                let Some(library) = weak.upgrade() else {
                    return;
                };
                let progress = library.describe_progress();
                if progress.pending == 0 {
                    if progress.described + progress.undescribable > 0 {
                        tracing::info!(
                            described = progress.described,
                            undescribable = progress.undescribable,
                            s = format!("{:.1}", started.elapsed().as_secs_f64()),
                            "extrinsic descriptors complete"
                        );
                    }
                    return;
                }
                if let Err(e) = library.describe_step(32, &load) {
                    tracing::warn!(error = %e, "describing stored shapes: trying again in 5 s");
                    drop(library);
                    std::thread::sleep(Duration::from_secs(5));
                    continue;
                }
                if last_log.elapsed() > Duration::from_secs(10) {
                    last_log = Instant::now();
                    tracing::info!(
                        pending = progress.pending,
                        "computing the extrinsic descriptors of stored shapes"
                    );
                }
            }
        })
}
