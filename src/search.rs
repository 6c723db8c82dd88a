//! `heatseek search MODEL [--k 10] [--method ssbof|bof|shapedna] [--json]
//! (--data DIR | --server URL)`: the library's nearest shapes to a model, as
//! a ranked table or as the API's JSON.
//!
//! With `--data` the store is opened directly (the server must not hold it)
//! and the model goes through the same pipeline and `Library::search` as
//! `POST /search`; with `--server` it is posted there.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use heatseek_ingest::{process, Method};
use heatseek_mesh::Input;
use serde_json::{json, Value};

use crate::ingest::{open_library, StoreArgs};

#[derive(clap::Args)]
pub struct Args {
    /// The model to search with (OBJ, glTF/GLB, OFF, PLY, STL).
    model: PathBuf,
    /// How many matches (may be as large as the library).
    #[arg(long, default_value_t = 10)]
    k: usize,
    /// ssbof, bof or shapedna.
    #[arg(long, default_value = "ssbof")]
    method: String,
    /// Only shapes of this collection.
    #[arg(long)]
    collection: Option<String>,
    /// The API's JSON instead of a table.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    store: StoreArgs,
    /// Ask a running server instead of opening the store.
    #[arg(long, conflicts_with = "data")]
    server: Option<String>,
    /// The server's read key (also HEATSEEK_KEY).
    #[arg(long, env = "HEATSEEK_KEY", hide_env_values = true)]
    key: Option<String>,
}

pub fn run(args: &Args) -> anyhow::Result<ExitCode> {
    let method: Method = args
        .method
        .parse()
        .map_err(|e: String| anyhow::anyhow!(e))?;
    let bytes = crate::ingest::read_model(&args.model).map_err(|e| anyhow::anyhow!(e))?;
    let file_name = args
        .model
        .file_name()
        .map(|n| n.to_string_lossy().into_owned());
    let answer: Value = match &args.server {
        Some(url) => {
            let client = crate::remote::Client::new(url, args.key.clone());
            let mut path = format!(
                "/search?k={}&method={}&filename={}",
                args.k,
                method.name(),
                crate::remote::encode_query(file_name.as_deref().unwrap_or(""))
            );
            if let Some(c) = &args.collection {
                path.push_str(&format!("&collection={}", crate::remote::encode_query(c)));
            }
            let a = client.call_retrying("POST", &path, Some(&bytes), 10)?;
            if a.status != 200 {
                anyhow::bail!(
                    "{} ({}): {}",
                    a.body["error"]["code"].as_str().unwrap_or("error"),
                    a.status,
                    a.body["error"]["message"].as_str().unwrap_or("")
                );
            }
            a.body
        }
        None => {
            let start = Instant::now();
            let config = args.store.config()?;
            let library = open_library(&config)?;
            let input = Input {
                bytes: &bytes,
                name: file_name.as_deref(),
                format: None,
                folder: None,
            };
            // no thumbnail of the query: nothing shows it (at 5M vertices
            // it was a fifth of the search)
            let params = heatseek_ingest::PipelineParams {
                thumbnail_size: 0,
                ..library.params().clone()
            };
            let processed = process(&input, &config.mesh, &params)?;
            let vectors = library.query_vectors(&processed)?;
            let r = library.search(
                &vectors,
                method,
                args.k,
                args.collection.as_deref(),
                None,
                &|v, t| Ok(processed.encode(v, t)?),
            )?;
            // Through text, so that f32 distances print as the API prints
            // them (shortest f32 form), not widened to f64.
            let mut matches: Value = serde_json::from_str(&serde_json::to_string(&r.matches)?)?;
            // The same fields as the API's matches.
            for m in matches.as_array_mut().into_iter().flatten() {
                let id = m["id"].clone();
                m["thumbnail"] = Value::String(format!("/shapes/{id}/thumbnail.png"));
            }
            json!({
                "matches": matches,
                "method": r.method.name(),
                "vocabulary": r.vocabulary,
                "took_ms": start.elapsed().as_secs_f64() * 1e3,
                "query": heatseek_server::query_summary(&processed),
            })
        }
    };
    if args.json {
        println!("{answer}");
    } else {
        println!(
            "{} matches by {} (vocabulary {}) in {:.0} ms; query: {} vertices, {}",
            answer["matches"].as_array().map_or(0, Vec::len),
            answer["method"].as_str().unwrap_or(""),
            answer["vocabulary"],
            answer["took_ms"].as_f64().unwrap_or(0.0),
            answer["query"]["mesh"]["vertices"],
            answer["query"]["repair_summary"].as_str().unwrap_or("")
        );
        println!("{:>5}  {:>12}  {:>8}  name", "rank", "distance", "id");
        for m in answer["matches"].as_array().into_iter().flatten() {
            println!(
                "{:>5}  {:>12.6}  {:>8}  {}",
                m["rank"],
                m["distance"].as_f64().unwrap_or(f64::NAN),
                m["id"],
                m["name"].as_str().unwrap_or("")
            );
        }
    }
    Ok(ExitCode::SUCCESS)
}
