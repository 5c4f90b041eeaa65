//! Success labels from datasets rest on reading `observation.environment_state` back into the
//! sim's `TaskState`: check the parse against the env's own task state, and that the drawer
//! task's predicate on parsed states agrees with the predicate on the live states.

use offline::data::task_state;
use sim::Env;

#[test]
fn environment_state_parses_back_into_the_sims_task_state() {
    let task = sim::DownstreamTask::by_name("open-drawer").unwrap();
    let mut env = task.make_env(&sim::SimConfig::default()).unwrap();
    let names = env.spec().env_state_names;
    let obs = env.reset(0).unwrap();
    let start_live = env.task_state();
    let start = task_state(&names, &obs.env_state);
    assert_eq!(start.joints, start_live.joints);
    assert_eq!(start.objects, start_live.objects);
    // Drive towards the handle and pull: compare the predicate on parsed vs live states.
    let mut agree = 0;
    for t in 0..40 {
        let a = if t < 20 {
            [0.0, -0.6, -0.4, 0.0, 1.0]
        } else {
            [0.0, -1.0, 0.0, 0.0, 1.0]
        };
        let o = env.step(&a).unwrap().obs;
        let live = task.success.check(&start_live, &env.task_state());
        let parsed = task
            .success
            .check(&start, &task_state(&names, &o.env_state));
        assert_eq!(live, parsed, "step {t}");
        agree += 1;
    }
    assert_eq!(agree, 40);
}
