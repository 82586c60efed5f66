//! What the `trainer` binary does, one module per subcommand.
pub mod eval;
pub mod export;
pub mod plots;
pub mod render;
pub mod simulate;
pub mod table;
pub mod train;
