//! A short pass of the structure-aware fuzzer (`aim bench fuzz` runs
//! millions): no decoder panics, and the generator reaches both valid and
//! rejected messages of every type (so it exercises more than the parser's
//! first check).

#[test]
fn no_decoder_panics_on_structured_mutated_or_random_input() {
    for target in aim_proto::fuzz::TARGETS {
        let r = aim_proto::fuzz::run(target, 1, 20_000);
        assert_eq!(r.inputs, 20_000);
        assert_eq!(r.panics, 0, "{target} panicked on {:?}", r.first_panic);
        assert!(
            r.accepted > 100,
            "{target}: only {} valid inputs",
            r.accepted
        );
        assert!(
            r.rejected > 100,
            "{target}: only {} rejected inputs",
            r.rejected
        );
    }
}

#[test]
fn the_same_seed_replays_the_same_inputs() {
    let a = aim_proto::fuzz::run("MapUpdate", 9, 2_000);
    let b = aim_proto::fuzz::run("MapUpdate", 9, 2_000);
    assert_eq!(a, b);
}
