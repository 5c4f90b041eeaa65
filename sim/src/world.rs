//! The MuJoCo state of one tabletop scene, addressed by name. This is the only module (with
//! `render`) that touches MuJoCo types; domains speak in names and metres.

use crate::env::{EnvError, ObjectPos, TaskState};
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::MjtObjBase;

/// Finger joint travel: each finger slides this far out from closed (metres).
pub(crate) const FINGER_TRAVEL: f64 = 0.03;
/// Gap between the finger pads when both fingers are closed (metres).
const FINGER_GAP_CLOSED: f64 = 0.012;

/// Something whose position the task state reports.
#[derive(Clone, Debug)]
pub(crate) enum Probe {
    /// A body's origin, e.g. a block centre.
    Body(&'static str),
    /// A site, e.g. a handle point.
    Site(&'static str),
}

/// A resolved probe: name and MuJoCo id.
#[derive(Clone, Debug)]
enum Resolved {
    Body(String, usize),
    Site(String, usize),
}

/// One compiled scene and its data, with the ids the env needs resolved once.
pub(crate) struct World {
    data: MjData<Box<MjModel>>,
    mocap: usize,
    hand_body: usize,
    hand_qpos: usize,
    hand_qvel: usize,
    finger_qpos: [usize; 2],
    finger_ctrl: [usize; 2],
    probes: Vec<Resolved>,
    joints: Vec<(String, usize)>,
}

impl World {
    /// Compiles `xml` and resolves the gripper and the given probes and joints.
    pub(crate) fn new(
        domain: &str,
        xml: &str,
        probes: &[Probe],
        joints: &[&str],
    ) -> Result<Self, EnvError> {
        let model_err = |message: String| EnvError::Model {
            domain: domain.to_string(),
            message,
        };
        let model = MjModel::from_xml_string(xml).map_err(|e| model_err(e.to_string()))?;
        let id = |kind, name: &str| {
            model
                .name_to_id(kind, name)
                .ok_or_else(|| model_err(format!("no {kind:?} named '{name}'")))
        };
        let qpos_of = |name: &str| -> Result<usize, EnvError> {
            Ok(model.jnt_qposadr()[id(MjtObjBase::mjOBJ_JOINT, name)?] as usize)
        };
        let hand_joint = id(MjtObjBase::mjOBJ_JOINT, "hand")?;
        let hand_body = id(MjtObjBase::mjOBJ_BODY, "hand")?;
        let mocap_body = id(MjtObjBase::mjOBJ_BODY, "mocap")?;
        let mocap = model.body_mocapid()[mocap_body] as usize;
        let finger_qpos = [qpos_of("finger_l")?, qpos_of("finger_r")?];
        let finger_ctrl = [
            id(MjtObjBase::mjOBJ_ACTUATOR, "finger_l")?,
            id(MjtObjBase::mjOBJ_ACTUATOR, "finger_r")?,
        ];
        let probes = probes
            .iter()
            .map(|p| match p {
                Probe::Body(n) => Ok(Resolved::Body(
                    n.to_string(),
                    id(MjtObjBase::mjOBJ_BODY, n)?,
                )),
                Probe::Site(n) => Ok(Resolved::Site(
                    n.to_string(),
                    id(MjtObjBase::mjOBJ_SITE, n)?,
                )),
            })
            .collect::<Result<Vec<_>, EnvError>>()?;
        let joints = joints
            .iter()
            .map(|n| Ok((n.to_string(), qpos_of(n)?)))
            .collect::<Result<Vec<_>, EnvError>>()?;
        let hand_qpos = model.jnt_qposadr()[hand_joint] as usize;
        let hand_qvel = model.jnt_dofadr()[hand_joint] as usize;
        let data = MjData::new(Box::new(model));
        Ok(Self {
            data,
            mocap,
            hand_body,
            hand_qpos,
            hand_qvel,
            finger_qpos,
            finger_ctrl,
            probes,
            joints,
        })
    }

    /// The compiled model (for the renderer).
    pub(crate) fn model(&self) -> &MjModel {
        self.data.model()
    }

    /// The data, for rendering.
    pub(crate) fn data_mut(&mut self) -> &mut MjData<Box<MjModel>> {
        &mut self.data
    }

    /// Back to the model's initial state (qpos0, zero velocities, warm-starts cleared).
    pub(crate) fn reset(&mut self) {
        self.data.reset();
    }

    /// qpos address of a named joint (a free joint's first coordinate).
    pub(crate) fn qpos_adr(&self, joint: &str) -> Option<usize> {
        let model = self.data.model();
        let id = model.name_to_id(MjtObjBase::mjOBJ_JOINT, joint)?;
        Some(model.jnt_qposadr()[id] as usize)
    }

    /// Teleports a free-jointed object to `pos`, upright and at rest.
    pub(crate) fn set_free(&mut self, joint: &str, pos: [f64; 3]) -> bool {
        let Some(adr) = self.qpos_adr(joint) else {
            return false;
        };
        let q = self.data.qpos_mut();
        q[adr..adr + 3].copy_from_slice(&pos);
        q[adr + 3..adr + 7].copy_from_slice(&[1.0, 0.0, 0.0, 0.0]);
        true
    }

    /// Sets a hinge or slide joint.
    pub(crate) fn set_joint(&mut self, joint: &str, value: f64) -> bool {
        let Some(adr) = self.qpos_adr(joint) else {
            return false;
        };
        self.data.qpos_mut()[adr] = value;
        true
    }

    /// Current qpos of a free object's position, if it has a free joint of that name.
    pub(crate) fn free_pos(&self, joint: &str) -> Option<[f64; 3]> {
        let adr = self.qpos_adr(joint)?;
        let q = self.data.qpos();
        Some([q[adr], q[adr + 1], q[adr + 2]])
    }

    /// Puts hand and mocap at `pos` with `yaw`, fingers at `opening` ∈ [0, 1], all at rest.
    pub(crate) fn set_gripper(&mut self, pos: [f64; 3], yaw: f64, opening: f64) {
        let quat = yaw_quat(yaw);
        self.set_mocap(pos, yaw);
        let (a, v) = (self.hand_qpos, self.hand_qvel);
        let q = self.data.qpos_mut();
        q[a..a + 3].copy_from_slice(&pos);
        q[a + 3..a + 7].copy_from_slice(&quat);
        let f = opening.clamp(0.0, 1.0) * FINGER_TRAVEL;
        for i in 0..2 {
            let adr = self.finger_qpos[i];
            self.data.qpos_mut()[adr] = f;
        }
        self.data.qvel_mut()[v..v + 6].fill(0.0);
        self.set_fingers(f);
    }

    /// Moves the mocap target (the hand follows through the weld during steps).
    pub(crate) fn set_mocap(&mut self, pos: [f64; 3], yaw: f64) {
        let m = self.mocap;
        self.data.mocap_pos_mut()[m] = pos;
        self.data.mocap_quat_mut()[m] = yaw_quat(yaw);
    }

    /// Sets both finger position targets (metres of travel from closed).
    pub(crate) fn set_fingers(&mut self, travel: f64) {
        for i in 0..2 {
            let c = self.finger_ctrl[i];
            self.data.ctrl_mut()[c] = travel;
        }
    }

    /// Recomputes positions from qpos without advancing time.
    pub(crate) fn forward(&mut self) {
        self.data.forward();
    }

    /// One physics step.
    pub(crate) fn step(&mut self) {
        self.data.step();
    }

    /// Whether positions and velocities are all finite.
    pub(crate) fn is_finite(&self) -> bool {
        self.data.qpos().iter().all(|v| v.is_finite())
            && self.data.qvel().iter().all(|v| v.is_finite())
    }

    /// Hand position (between the fingertips), world frame.
    pub(crate) fn hand_pos(&self) -> [f64; 3] {
        self.data.xpos()[self.hand_body]
    }

    /// Hand yaw about world z, radians.
    pub(crate) fn hand_yaw(&self) -> f64 {
        let [w, x, y, z] = self.data.xquat()[self.hand_body];
        (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
    }

    /// Gap between the finger pads, metres.
    pub(crate) fn finger_width(&self) -> f64 {
        let q = self.data.qpos();
        FINGER_GAP_CLOSED + q[self.finger_qpos[0]] + q[self.finger_qpos[1]]
    }

    /// Proprio state as [`crate::env::STATE_NAMES`].
    pub(crate) fn proprio(&self) -> Vec<f32> {
        let p = self.hand_pos();
        vec![
            p[0] as f32,
            p[1] as f32,
            p[2] as f32,
            self.hand_yaw() as f32,
            self.finger_width() as f32,
        ]
    }

    /// Ground truth: gripper, probe positions, joint values.
    pub(crate) fn task_state(&self) -> TaskState {
        let f = |p: [f64; 3]| [p[0] as f32, p[1] as f32, p[2] as f32];
        let objects = self
            .probes
            .iter()
            .map(|p| match p {
                Resolved::Body(n, id) => ObjectPos {
                    name: n.clone(),
                    pos: f(self.data.xpos()[*id]),
                },
                Resolved::Site(n, id) => ObjectPos {
                    name: n.clone(),
                    pos: f(self.data.site_xpos()[*id]),
                },
            })
            .collect();
        let q = self.data.qpos();
        let joints = self
            .joints
            .iter()
            .map(|(n, a)| (n.clone(), q[*a] as f32))
            .collect();
        TaskState {
            gripper: f(self.hand_pos()),
            objects,
            joints,
        }
    }
}

/// Quaternion (w, x, y, z) of a rotation by `yaw` about world z.
fn yaw_quat(yaw: f64) -> [f64; 4] {
    [(yaw / 2.0).cos(), 0.0, 0.0, (yaw / 2.0).sin()]
}
