//! Placeholder: replaced by the owning module's criterion suite.
fn main() {}
