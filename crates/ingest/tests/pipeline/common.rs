//! What the library tests share: a library with its worker on a real sled
//! store, uploads run to completion, a retrain.

use std::sync::Arc;
use std::time::Duration;

use heatseek_descriptor::VocabularyParams;
use heatseek_ingest::{Library, PipelineParams, Worker, WorkerConfig};
use heatseek_mesh::LoadOptions;
use heatseek_store::{
    DuplicatePolicy, NewUpload, RetrainTask, SledStore, Store, StoreOptions, Task, TaskStatus,
};

/// Opens (or reopens) the library in `path` with these parameters, and
/// starts its worker (two tasks at a time, no automatic training).
pub fn open(
    path: &std::path::Path,
    params: PipelineParams,
    vocabulary: VocabularyParams,
) -> (Arc<Library>, Worker) {
    let store: Arc<dyn Store> =
        Arc::new(SledStore::open(path, StoreOptions::default()).expect("store"));
    let library = Arc::new(Library::open(store, params, vocabulary).expect("library"));
    let worker = Worker::start(
        library.clone(),
        LoadOptions::default(),
        WorkerConfig {
            threads: 2,
            auto_train_after: 0,
            ..WorkerConfig::default()
        },
        None,
    )
    .expect("worker");
    (library, worker)
}

/// The defaults with fewer eigenpairs and one solver thread: quick
/// libraries of a few small meshes.
pub fn small_params() -> PipelineParams {
    PipelineParams {
        eigenpairs: 120,
        threads: 1,
        ..PipelineParams::default()
    }
}

/// An upload kept even if its mesh is already stored.
pub fn upload(name: &str, bytes: Vec<u8>, file: &str, collection: Option<String>) -> NewUpload {
    NewUpload {
        bytes,
        name: name.into(),
        file_name: Some(file.into()),
        format: None,
        collection,
        on_duplicate: DuplicatePolicy::Keep,
    }
}

/// Runs uploads through the worker and checks that each succeeded; returns
/// their finished tasks.
pub fn run(library: &Library, worker: &Worker, uploads: Vec<NewUpload>) -> Vec<Task> {
    let tasks = library.store().enqueue_ingest(uploads).unwrap();
    worker.submit(&tasks.iter().map(|t| t.id).collect::<Vec<_>>());
    worker.wait_idle();
    tasks
        .iter()
        .map(|t| {
            let t = library.store().task(t.id).unwrap().unwrap();
            assert_eq!(t.status, TaskStatus::Succeeded, "{:?}", t.error);
            t
        })
        .collect()
}

/// Trains a vocabulary through the worker; returns its version.
pub fn retrain(library: &Library, worker: &Worker) -> u32 {
    let task = library
        .store()
        .enqueue_retrain(RetrainTask::default())
        .unwrap();
    worker.submit(&[task.id]);
    let done = worker
        .wait_for(task.id, Duration::from_secs(300))
        .unwrap()
        .unwrap();
    assert_eq!(done.status, TaskStatus::Succeeded, "{:?}", done.error);
    done.vocabulary.unwrap()
}
