//! The integration suite as one test binary, as ripgrep's is: the library, rerun, tract and
//! candle are linked once instead of once per file, and `cargo test --release NAME` still picks
//! tests by name (`cargo test --release map::` runs one file's).

mod common;

mod calibrate;
mod corruption;
mod decode;
mod describe;
mod docs;
mod eval;
mod ingest;
mod layers;
mod localize;
mod map;
mod pretrained_cnn;
mod recordings;
mod simulate;
mod tools;
mod track;
