//! What the `trainer` binary does, one module per subcommand. Each takes values
//! (configurations, paths, counts) and checkpoints, never the command line, so that
//! `table` can run `train`'s code for each cell and tests can call any of them.
pub mod animation;
pub mod anysize;
pub mod bench;
pub mod curves;
pub mod distill;
pub mod eval;
pub mod export;
pub mod paper_gap;
pub mod plots;
pub mod render;
pub mod robustness;
pub mod simulate;
pub mod speed;
pub mod table;
pub mod train;
