//! Keeps the fuzzer honest in CI: 10 000 cases of every generator (a fixed seed), the
//! decodable envelopes through the agent lane, and nothing may panic, break a promise or
//! over-allocate. The ≥ 10⁶-case run is the `seal-fuzz` command (see the crate docs).

use seal_fuzz::gen::Generator;
use seal_fuzz::lane::LaneConfig;
use seal_fuzz::Options;

#[global_allocator]
static ALLOC: seal_fuzz::alloc::PeakAlloc = seal_fuzz::alloc::PeakAlloc;

/// 130 000 cases in all: about 20 s of CPU (10–15 s on two idle cores).
const PER_GENERATOR: u64 = 10_000;

#[test]
fn every_generator_runs_clean_and_reaches_every_stage() {
    let opts = Options {
        seed: 14,
        cases: PER_GENERATOR * Generator::ALL.len() as u64,
        jobs: 2,
        // A fifth of the default agent steps (all decodable envelopes are still offered):
        // steps are the costly part.
        lane: LaneConfig {
            span: 390 * 30,
            step_every: 390,
        },
        ..Options::default()
    };
    let s = seal_fuzz::run(&opts).expect("fixtures set up");
    eprint!("{s}");
    assert!(s.clean(), "the fuzzer found something:\n{s}");
    assert!(s.alloc_measured, "the counting allocator is not installed");
    for g in Generator::ALL {
        let st = &s.gens[&g];
        assert_eq!(st.cases, PER_GENERATOR, "{}", g.name());
        // Every generator gets inputs both accepted and refused.
        let accepted = ["accepted", "ok", "loaded", "restored", "absent"]
            .iter()
            .filter_map(|k| st.stages.get(k))
            .sum::<u64>();
        if g != Generator::ValidBody {
            assert!(
                accepted > 0 && accepted < st.cases,
                "{}: {:?}",
                g.name(),
                st.stages
            );
        }
    }
    // Byte mutations reach both zstd and bincode, structured ones the validation.
    for (g, stage) in [
        (Generator::BodyBytes, "zstd"),
        (Generator::BincodeBytes, "bincode"),
        (Generator::ZstdFrames, "zstd"),
        (Generator::Tiles, "invalid"),
        (Generator::Trajectory, "invalid"),
        (Generator::Frames, "invalid"),
        (Generator::Header, "checksum"),
        (Generator::Checkpoint, "restored"),
    ] {
        assert!(
            s.gens[&g].stages.get(stage).copied().unwrap_or(0) > 0,
            "{} never reached {stage}",
            g.name()
        );
    }
    // The agent consumed fuzzed envelopes: tiles in its team map, range edges from
    // fuzzed trajectories.
    let (_, lane) = s.lane.expect("lane on");
    assert!(lane.steps > 0 && lane.offered_valid > 0, "{lane:?}");
    assert!(lane.neighbour_tiles > 0 && lane.range_edges > 0, "{lane:?}");
}

#[test]
fn the_same_seed_gives_the_same_figures_whatever_the_jobs() {
    let run = |jobs: usize| {
        seal_fuzz::run(&Options {
            seed: 3,
            cases: 13 * 400,
            jobs,
            lane: LaneConfig {
                span: 39 * 20,
                step_every: 39,
            },
            ..Options::default()
        })
        .expect("fixtures set up")
    };
    let (a, b) = (run(1), run(2));
    for g in Generator::ALL {
        assert_eq!(a.gens[&g].stages, b.gens[&g].stages, "{}", g.name());
    }
    let (la, lb) = (a.lane.expect("lane").1, b.lane.expect("lane").1);
    assert_eq!(
        (
            la.agents,
            la.steps,
            la.offered,
            la.envelopes_rejected,
            la.neighbour_tiles,
            la.range_edges
        ),
        (
            lb.agents,
            lb.steps,
            lb.offered,
            lb.envelopes_rejected,
            lb.neighbour_tiles,
            lb.range_edges
        )
    );
}
