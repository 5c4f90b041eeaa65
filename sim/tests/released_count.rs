//! `InteractionTracker::moved_released`, the released `count.py`'s rule, against hand-made task
//! states: the target moved more than 0.05 in its own units (radians for the door's hinge,
//! metres either way for the drawer's slide), where `interacted` asks 5 cm of arc or 3 cm open.
use sim::{InteractionRule, InteractionTracker, ObjectPos, TaskState};

fn joint_state(name: &str, v: f32) -> TaskState {
    TaskState {
        gripper: [0.0; 3],
        objects: vec![],
        joints: vec![(name.into(), v)],
    }
}

fn track(rule: InteractionRule, path: &[TaskState]) -> InteractionTracker {
    let mut t = InteractionTracker::new(rule, &path[0]);
    for s in &path[1..] {
        t.observe(s);
    }
    t
}

fn door() -> InteractionRule {
    InteractionRule::Arc {
        joint: "door_hinge".into(),
        radius_m: 0.1796,
        min_m: 0.05,
    }
}

fn drawer() -> InteractionRule {
    InteractionRule::Opened {
        joint: "drawer_slide".into(),
        min_m: 0.03,
    }
}

#[test]
fn door_counts_radians_not_arc() {
    let h = |v| joint_state("door_hinge", v);
    // 0.1 rad is 18 mm of arc: count.py counts it, our rule does not.
    let t = track(door(), &[h(0.0), h(-0.1), h(-0.02)]);
    assert!(t.moved_released() && !t.interacted());
    // 0.3 rad (54 mm) counts under both.
    let t = track(door(), &[h(0.2), h(0.5), h(0.3)]);
    assert!(t.moved_released() && t.interacted());
    let t = track(door(), &[h(0.0), h(0.04)]);
    assert!(!t.moved_released() && !t.interacted());
}

#[test]
fn drawer_counts_either_direction_at_five_centimetres() {
    let s = |v| joint_state("drawer_slide", v);
    // Pushed 6 cm shut: count.py counts it, ours (opened further) does not.
    let t = track(drawer(), &[s(0.08), s(0.02)]);
    assert!(t.moved_released() && !t.interacted());
    // Opened 4 cm: ours counts it, count.py asks more than 5.
    let t = track(drawer(), &[s(0.05), s(0.09), s(0.06)]);
    assert!(!t.moved_released() && t.interacted());
}

#[test]
fn blocks_agree() {
    let at = |x| TaskState {
        gripper: [0.0; 3],
        objects: vec![ObjectPos {
            name: "block_pink".into(),
            pos: [x, 0.0, 0.02],
        }],
        joints: vec![],
    };
    let rule = InteractionRule::Moved {
        objects: vec!["block_pink".into()],
        min_m: 0.05,
    };
    let t = track(rule.clone(), &[at(0.0), at(0.07), at(0.01)]);
    assert!(t.moved_released() && t.interacted());
    let t = track(rule, &[at(0.0), at(0.03)]);
    assert!(!t.moved_released() && !t.interacted());
}
