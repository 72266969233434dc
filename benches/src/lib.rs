//! Benches live in benches/benches/*.rs.
