//! How much memory a sled store keeps after its trees are scanned (the scan
//! a query node's start makes), against `cache_bytes`.
//!
//! ```sh
//! heatseek bench store --synthetic 100000 --keep /tmp/s100k --write-only
//! cargo run -p heatseek-store --example scan_memory -- /tmp/s100k [CACHE_BYTES]
//! ```
//!
//! Prints the process's resident memory after opening, after each scan, and
//! after a second scan of the encodings (whether it is kept per scan or per
//! page read).

use heatseek_store::{SledStore, Store, StoreOptions};

fn resident_mb() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1)?.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb / 1024)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let dir = args
        .next()
        .ok_or("usage: scan_memory STORE_DIR [CACHE_BYTES]")?;
    let options = StoreOptions {
        cache_bytes: match args.next() {
            Some(c) => c.parse()?,
            None => StoreOptions::default().cache_bytes,
        },
        ..StoreOptions::default()
    };
    println!("cache_bytes {}", options.cache_bytes);
    let store = SledStore::open(&dir, options)?;
    println!("opened: {} MB resident", resident_mb());
    let mut shapes = 0usize;
    store.scan_shapes(&mut |_| {
        shapes += 1;
        Ok(())
    })?;
    println!("{shapes} shape records scanned: {} MB", resident_mb());
    let Some(version) = store.current_vocabulary()? else {
        return Err("the store has no vocabulary".into());
    };
    for pass in ["first", "second"] {
        let mut n = 0usize;
        store.scan_encodings(version, &mut |_, _| {
            n += 1;
            Ok(())
        })?;
        println!("{n} encodings scanned ({pass} pass): {} MB", resident_mb());
    }
    let mut n = 0usize;
    store.scan_extrinsic(&mut |_, _| {
        n += 1;
        Ok(())
    })?;
    println!("{n} extrinsic descriptors scanned: {} MB", resident_mb());
    Ok(())
}
