//! The planned path allocates nothing: a counting global allocator counts this thread's allocations
//! while the hot calls run (building evidence, pushing into the history, every rule, the auto combiner,
//! the decision rule).

use robodiag_fusion::{AutoCombiner, DecisionOptions, FusionPlan, Rule};
use robodiag_testkit::{CountingAllocator, count};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn count_allocations(f: impl FnOnce()) -> usize {
    count(f).1
}

#[test]
fn planned_combination_allocates_nothing() {
    let classes = 10;
    let plan = FusionPlan::singletons_and_theta(classes).unwrap();
    let mut ws = plan.workspace(10);
    let mut history = plan.history(5).unwrap();
    let mut row = vec![0.0; plan.width()];
    let mut fused = vec![0.0; plan.width()];
    let mut probs = vec![0.0; classes];
    let auto = AutoCombiner::new(0.6).unwrap();
    let opts = DecisionOptions {
        min_belief: 0.3,
        max_uncertainty: 0.5,
        min_margin: 0.05,
        ..Default::default()
    };
    // The check must be able to fail: allocating inside the window is counted.
    assert!(count_allocations(|| drop(std::hint::black_box(vec![1u8; 16]))) > 0);

    let mut decided = 0;
    let n = count_allocations(|| {
        for window in 0..50 {
            // A classifier output that drifts between classes 0 and 3.
            probs.fill(0.02);
            probs[window % 4] = 1.0 - 0.02 * (classes as f64 - 1.0);
            plan.evidence_from_probabilities(&probs, 0.9, &mut row)
                .unwrap();
            history.push(&row).unwrap();
            for rule in [
                Rule::Dempster,
                Rule::Yager,
                Rule::Murphy,
                Rule::Deng,
                Rule::Improved,
            ] {
                plan.process_combine(rule, history.evidences(), &mut ws, &mut fused)
                    .unwrap();
            }
            let summary = plan
                .process_auto(&auto, history.evidences(), &mut ws, &mut fused)
                .unwrap();
            assert!(summary.evidences <= 5);
            if plan.decide(&fused, &opts).class().is_some() {
                decided += 1;
            }
            if history.len() >= 2 {
                let two = &history.evidences()[..2 * plan.width()];
                plan.process_combine(Rule::Pcr5, two, &mut ws, &mut fused)
                    .unwrap();
            }
            // Errors are allocation-free too.
            assert!(
                plan.process_combine(Rule::Dempster, &[], &mut ws, &mut fused)
                    .is_err()
            );
        }
    });
    assert_eq!(n, 0, "the planned path allocated {n} times");
    assert!(decided > 0);
}
