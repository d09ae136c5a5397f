//! `cargo bench`: the same throughput figures as `ferret bench scenes` and `ferret bench run`
//! (docs/BENCHMARKS.md records them).

fn main() -> anyhow::Result<()> {
    ferret::runner::init_thread_pools(None);
    ferret::bench::scenes(200, None)?;
    ferret::bench::run(None, 100, Default::default(), None)
}
