//! Retraining the vocabulary and the atomic switch.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;
use std::time::Instant;

use heatseek_descriptor::Vocabulary;
use heatseek_index::Index;
use heatseek_store::{now_ms, Encoding, RetrainTask, ShapeId, VocabularyRecord};

use super::snapshot::{encoding_indexes, finish_indexes, retag, signature_name};
use super::types::LibraryError;
use super::Library;
use crate::pipeline::reencode;
use crate::PipelineError;

impl Library {
    /// Trains a new vocabulary from the stored summaries, re-encodes every
    /// shape under it and switches atomically:
    ///
    /// 1. train (no lock: searches and ingests go on under the old version);
    /// 2. write the vocabulary record and every shape's encoding under the
    ///    new version beside the old ones (no lock);
    /// 3. under the writer lock: encode shapes committed meanwhile, drop
    ///    shapes deleted meanwhile, make the version current in the store (one
    ///    acknowledged write), then swap the in-memory snapshot.
    ///
    /// A crash before step 3's store write leaves the old version current;
    /// the next [`Library::open`] removes the orphaned encodings.
    pub fn retrain(&self, request: &RetrainTask) -> Result<Arc<VocabularyRecord>, LibraryError> {
        self.retrain_with_hook(request, &mut |_| {})
    }

    /// [`Library::retrain`] with a hook called at each step ("trained",
    /// "encoded", "switched"), for tests and progress reports.
    pub fn retrain_with_hook(
        &self,
        request: &RetrainTask,
        hook: &mut dyn FnMut(&str),
    ) -> Result<Arc<VocabularyRecord>, LibraryError> {
        self.retrain_on(request, None, hook)
    }

    /// [`Library::retrain_with_hook`] with the words learned from the shapes
    /// in `train_on` only (all shapes when `None`); every shape is still
    /// re-encoded. The evaluation uses it to keep the reported half of a
    /// benchmark out of the vocabulary.
    pub fn retrain_on(
        &self,
        request: &RetrainTask,
        train_on: Option<&HashSet<ShapeId>>,
        hook: &mut dyn FnMut(&str),
    ) -> Result<Arc<VocabularyRecord>, LibraryError> {
        let start = Instant::now();
        let mut params = self.vocabulary_params.clone();
        if let Some(w) = request.words {
            params.words = w;
        }
        if let Some(n) = request.samples {
            params.max_samples = n;
        }
        if let Some(seed) = request.seed {
            params.seed = seed;
        }
        if params.words < 2 || params.words > 256 {
            return Err(LibraryError::Training(format!(
                "a vocabulary needs between 2 and 256 words, not {}",
                params.words
            )));
        }
        // 1. Pool the summaries' micro-cluster signatures; each shape's
        // weights sum to 1, so every shape counts the same however finely it
        // is meshed.
        let d = self.params.signature.dim();
        let mut pool = heatseek_descriptor::PointSet::new(d);
        let mut weights = Vec::new();
        let (mut shapes, mut other) = (0u64, 0u64);
        self.store.scan_summaries(&mut |id, summary| {
            if train_on.is_some_and(|only| !only.contains(&id)) {
                return Ok(());
            }
            if summary.signature != self.params.signature {
                other += 1;
                return Ok(());
            }
            let (points, w) = summary.training_points();
            for (i, p) in points.rows().enumerate() {
                pool.push(p);
                weights.push(w[i]);
            }
            shapes += 1;
            Ok(())
        })?;
        if shapes == 0 && other > 0 {
            return Err(LibraryError::Training(format!(
                "none of the {other} stored shapes was described with the configured signature {} \
                 (set [pipeline.signature] to the one they were ingested with)",
                signature_name(&self.params.signature)
            )));
        }
        if shapes == 0 {
            return Err(LibraryError::Training(
                "the library holds no shapes to train on".into(),
            ));
        }
        let vocabulary = Vocabulary::train(&pool, &weights, self.params.signature.clone(), &params)
            .map_err(|e| LibraryError::Training(e.to_string()))?;
        drop(pool);
        let version = self.store.next_vocabulary_version()?;
        let record = Arc::new(VocabularyRecord {
            version,
            vocabulary,
            params,
            ssbof_time: self.params.ssbof_time,
            trained_on: shapes,
            created_ms: now_ms(),
            train_ms: start.elapsed().as_secs_f64() * 1e3,
        });
        self.store.put_vocabulary(&record)?;
        hook("trained");

        // 2. Re-encode every stored shape from its summary.
        let words = record.vocabulary.words();
        let capacity = if self.indexes {
            self.store.shape_count()?
        } else {
            0
        };
        let (mut bof, mut ssbof) = encoding_indexes(words, capacity, &self.ranking)?;
        // Without indexes (an ingest-only library) only the ids are kept.
        let mut encoded_ids: HashSet<ShapeId> = HashSet::new();
        // Chunks of summaries are re-encoded in parallel (rayon) while the
        // scan reads the next ones; each chunk's encodings are written
        // before the next is read, so memory stays bounded.
        let mut chunk: Vec<(ShapeId, heatseek_store::ShapeSummary)> = Vec::with_capacity(512);
        let flush_chunk = |chunk: &mut Vec<(ShapeId, heatseek_store::ShapeSummary)>,
                           bof: &mut Index,
                           ssbof: &mut Index,
                           ids: &mut HashSet<ShapeId>|
         -> Result<(), LibraryError> {
            use rayon::prelude::*;
            let encoded: Vec<(ShapeId, Encoding)> = chunk
                .par_iter()
                .map(|(id, s)| Ok((*id, reencode(s, &record.vocabulary, record.ssbof_time)?)))
                .collect::<Result<_, PipelineError>>()?;
            for (id, e) in &encoded {
                ids.insert(*id);
                if self.indexes {
                    bof.insert(*id, &self.ranked(&e.bof))?;
                    ssbof.insert(*id, &self.ranked(&e.ssbof))?;
                }
            }
            self.store.put_encodings(version, &encoded)?;
            chunk.clear();
            Ok(())
        };
        let mut failure = None;
        self.store
            .scan_summaries(&mut |id, summary| {
                chunk.push((id, summary));
                if chunk.len() == 512 {
                    if let Err(e) = flush_chunk(&mut chunk, &mut bof, &mut ssbof, &mut encoded_ids)
                    {
                        failure = Some(e);
                        return Err(heatseek_store::StoreError::Encode(
                            "re-encoding failed".into(),
                        ));
                    }
                }
                Ok(())
            })
            .map_err(|e| match failure.take() {
                Some(f) => f,
                None => e.into(),
            })?;
        flush_chunk(&mut chunk, &mut bof, &mut ssbof, &mut encoded_ids)?;
        hook("encoded");
        // The new version's radii, outside the writer lock (ingest and the
        // old version's scaled ranking go on); the writes made meanwhile are
        // added under it below, keeping them exact.
        if self.indexes {
            finish_indexes(&mut bof, &mut ssbof, &self.ranking, true);
        }

        // 3. Catch up with writes made meanwhile and switch.
        let _w = self.lock_writer();
        let (present, tags): (Vec<ShapeId>, HashMap<ShapeId, u32>) = {
            let s = self.read();
            (
                s.shapes.keys().copied().collect(),
                s.shapes.iter().map(|(&id, e)| (id, e.tag)).collect(),
            )
        };
        let mut late = Vec::new();
        for &id in &present {
            if !encoded_ids.contains(&id) {
                if let Some(summary) = self.store.summary(id)? {
                    late.push((
                        id,
                        reencode(&summary, &record.vocabulary, record.ssbof_time)?,
                    ));
                }
            }
        }
        self.store.put_encodings(version, &late)?;
        if self.indexes {
            for (id, e) in &late {
                bof.insert(*id, &self.ranked(&e.bof))?;
                ssbof.insert(*id, &self.ranked(&e.ssbof))?;
            }
        }
        let gone: Vec<ShapeId> = bof
            .ids()
            .iter()
            .filter(|id| !tags.contains_key(id))
            .copied()
            .collect();
        for id in gone {
            bof.remove(id);
            ssbof.remove(id);
        }
        retag(&mut bof, &mut ssbof, &tags)?;
        // A shared store refuses the switch while shapes committed by other
        // processes lack an encoding of the new version: encode, retry.
        let mut round = 0;
        loop {
            round += 1;
            match self.store.set_current_vocabulary(version) {
                Err(heatseek_store::StoreError::MissingEncodings { shapes, .. }) if round < 20 => {
                    let mut late = Vec::new();
                    for id in shapes {
                        if let Some(summary) = self.store.summary(id)? {
                            late.push((
                                id,
                                reencode(&summary, &record.vocabulary, record.ssbof_time)?,
                            ));
                        }
                    }
                    self.store.put_encodings(version, &late)?;
                }
                r => break r?,
            }
        }
        {
            let mut s = self.write();
            s.vocabulary = Some(record.clone());
            if self.indexes {
                s.bof = Some(bof);
                s.ssbof = Some(ssbof);
            }
        }
        hook("switched");
        if self.indexes {
            if let Err(e) = self.checkpoint_radii() {
                tracing::warn!(error = %e, "the new vocabulary's radii could not be checkpointed");
            }
        }
        // Old versions' encodings are no longer read.
        self.store.retain_encodings(Some(version))?;
        Ok(record)
    }
}
