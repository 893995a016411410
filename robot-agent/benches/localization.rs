//! Localization benches (placeholder; filled by the pf/dgorl/mapmatch work).
use criterion::{criterion_group, criterion_main, Criterion};
fn noop(_c: &mut Criterion) {}
criterion_group!(benches, noop);
criterion_main!(benches);
