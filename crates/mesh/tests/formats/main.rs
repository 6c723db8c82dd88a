//! Loading every format: round trips through the writers, glTF features
//! (accessors, sparse, Draco, scenes), and malformed input with its typed
//! error. One test binary with a module per area, rather than one per file:
//! each binary links every dependency again.

mod gltf_features;
mod malformed;
mod roundtrip;
