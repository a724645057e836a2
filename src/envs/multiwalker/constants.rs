//! MJCF names and physical constants of the Multi-Walker model.
//!
//! Names are prefixes completed with the walker index by [`indexed`] (`hull_0`, `hip_L_3`, …);
//! the body, joint, geom and actuator of one part share its name (MuJoCo keeps one namespace per
//! object kind). The numbers are Box2D's (PettingZoo multiwalker_v9, SCALE 30 px/m), in metres,
//! seconds, kilograms and radians; Box2D's y is our z.

/// Hull body, its mesh geom and mesh asset; completed with the walker index.
pub const HULL: &str = "hull";
/// Hull slide joint along x; completed with the walker index.
pub const HULL_X: &str = "hull_x";
/// Hull slide joint along z; completed with the walker index.
pub const HULL_Z: &str = "hull_z";
/// Hull hinge (the hull angle); completed with the walker index.
pub const ROOT: &str = "root";
/// Left and right thigh bodies and geoms; completed with the walker index.
pub const THIGH: [&str; 2] = ["thigh_L", "thigh_R"];
/// Left and right shin bodies and geoms; completed with the walker index.
pub const SHIN: [&str; 2] = ["shin_L", "shin_R"];
/// Left and right hip hinges and motors; completed with the walker index.
pub const HIP: [&str; 2] = ["hip_L", "hip_R"];
/// Left and right knee hinges and motors; completed with the walker index.
pub const KNEE: [&str; 2] = ["knee_L", "knee_R"];
/// The package body and geom.
pub const PACKAGE: &str = "package";
/// Package slide joint along x.
pub const PACKAGE_X: &str = "package_x";
/// Package slide joint along z.
pub const PACKAGE_Z: &str = "package_z";
/// Package hinge.
pub const PACKAGE_ROT: &str = "package_rot";
/// The heightfield asset and its geom.
pub const TERRAIN: &str = "terrain";

/// The name of part `prefix` of walker `i` (`hull_2`).
pub fn indexed(prefix: &str, i: usize) -> String {
    format!("{prefix}_{i}")
}

/// Joints (and motors) of one walker in action order: hip_L, knee_L, hip_R, knee_R.
pub const JOINTS: [&str; 4] = [HIP[0], KNEE[0], HIP[1], KNEE[1]];

/// Box2D pixels per metre.
pub const SCALE: f64 = 30.0;
/// Seconds per env step (Box2D FPS 50).
pub const ENV_DT: f64 = 1.0 / 50.0;
/// Gravity along z, m/s².
pub const GRAVITY: f64 = -10.0;

/// Terrain vertex spacing along x, m (14 px).
pub const TERRAIN_STEP: f64 = 14.0 / SCALE;
/// Mean terrain height, m (VIEWPORT_H / SCALE / 4).
pub const TERRAIN_HEIGHT: f64 = 10.0 / 3.0;
/// Flat vertices at the start of the terrain.
pub const TERRAIN_STARTPAD: usize = 20;
/// Grass segment length in vertices (counters drawn in TERRAIN_GRASS/2 ..= TERRAIN_GRASS − 1).
pub const TERRAIN_GRASS: usize = 10;
/// Heightfield top (elevation 1 in `hfield_data`), m.
pub const TERRAIN_Z_TOP: f64 = 20.0 / 3.0;
/// Heightfield base thickness below z = 0, m.
pub const TERRAIN_Z_BOTTOM: f64 = 1.0;
/// Heightfield half size along y, m.
pub const TERRAIN_HALF_Y: f64 = 1.0;
/// Terrain vertices between neighbouring walkers (walker i stands at vertex 10(i + 1)).
pub const WALKER_SPACING: usize = 10;

/// Hull pentagon (x, z) in the body frame, m, shape (5, 2).
pub const HULL_POLY: [(f64, f64); 5] = [
    (-30.0 / SCALE, 9.0 / SCALE),
    (6.0 / SCALE, 9.0 / SCALE),
    (34.0 / SCALE, 1.0 / SCALE),
    (34.0 / SCALE, -8.0 / SCALE),
    (-30.0 / SCALE, -8.0 / SCALE),
];
/// Hull density (Box2D, per m²).
pub const HULL_DENSITY: f64 = 5.0;
/// Half thickness of every part along y, m.
pub const HALF_Y: f64 = 0.2;
/// Hip anchor below the hull origin, m (LEG_DOWN).
pub const HIP_Z: f64 = -8.0 / SCALE;
/// Thigh width, m (LEG_W).
pub const THIGH_W: f64 = 8.0 / SCALE;
/// Shin width, m (0.8 LEG_W).
pub const SHIN_W: f64 = 0.8 * 8.0 / SCALE;
/// Thigh and shin length, m (LEG_H).
pub const LEG_H: f64 = 34.0 / SCALE;
/// Leg density (Box2D, per m²).
pub const LEG_DENSITY: f64 = 1.0;
/// Thigh reference angle relative to the hull: left −0.05, right +0.05 rad.
pub const THIGH_REF: [f64; 2] = [-0.05, 0.05];
/// Hip range, rad.
pub const HIP_RANGE: [f64; 2] = [-0.8, 1.1];
/// Knee range, rad.
pub const KNEE_RANGE: [f64; 2] = [-1.6, -0.1];
/// Knee angle at the start, rad.
pub const KNEE_START: f64 = -0.1;

/// Package height, m.
pub const PACKAGE_H: f64 = 10.0 / SCALE;
/// Package length per walker, m (L = 8n/1.75).
pub const PACKAGE_LEN_PER_WALKER: f64 = 8.0 / 1.75;
/// Package density (Box2D, per m²).
pub const PACKAGE_DENSITY: f64 = 1.0;
/// Gap between the highest hull top and the package bottom at the start, m.
pub const PACKAGE_LIFT: f64 = 2.0 / 3.0;

/// Motor torque limit, N·m.
pub const MOTOR_TORQUE: f64 = 80.0;
/// Hip target speed, rad/s.
pub const SPEED_HIP: f64 = 4.0;
/// Knee target speed, rad/s.
pub const SPEED_KNEE: f64 = 6.0;
/// Target speed of each joint in action order, rad/s.
pub const SPEEDS: [f64; 4] = [SPEED_HIP, SPEED_KNEE, SPEED_HIP, SPEED_KNEE];

/// Lidar range, m.
pub const LIDAR_RANGE: f64 = 160.0 / SCALE;
/// Lidar rays per walker.
pub const LIDAR_RAYS: usize = 10;
/// Angle between lidar rays, rad (ray k points along (sin 0.15k, 0, −cos 0.15k)).
pub const LIDAR_STEP: f64 = 0.15;
/// Re-casts past the walker's own legs, at most.
pub const LIDAR_MAX_RECASTS: usize = 4;

/// Largest initial force on each hull along x, N (drawn in U(−5, 5)).
pub const INIT_FORCE: f64 = 5.0;
/// Gap between the lowest foot point and the highest terrain near the walker, m.
pub const FOOT_CLEARANCE: f64 = 0.01;
/// Half width of the terrain window under a walker used for the start height, m.
pub const CLEARANCE_WINDOW: f64 = 1.0;

/// Box2D friction of the terrain.
pub const FRICTION_TERRAIN: f64 = 2.5;
/// Box2D friction of the hull.
pub const FRICTION_HULL: f64 = 0.1;
/// Box2D friction of the legs.
pub const FRICTION_LEG: f64 = 0.2;
/// Box2D friction of the package.
pub const FRICTION_PACKAGE: f64 = 0.5;

/// Geom group of the terrain.
pub const GROUP_TERRAIN: usize = 0;
/// Geom group of the walkers.
pub const GROUP_WALKERS: usize = 1;
/// Geom group of the package.
pub const GROUP_PACKAGE: usize = 2;

/// Hull shaping: −5 |hull angle|.
pub const ANGLE_SHAPING: f64 = 5.0;
/// Package shaping per metre (130 px / SCALE), times forward_reward.
pub const FORWARD_SHAPING: f64 = 130.0 / SCALE;
/// Observation scale of the hull angular velocity (2 / FPS).
pub const OBS_OMEGA: f64 = 0.04;
/// Observation scale of the hull x velocity (0.3 · 20 / FPS).
pub const OBS_VX: f64 = 0.12;
/// Observation scale of the hull z velocity (0.3 · 13.33 / FPS).
pub const OBS_VZ: f64 = 0.08;
/// Observation size per walker.
pub const OBS_DIM: usize = 31;
/// Own features per walker (hull 4, legs 10, lidar 10) in the centralised state.
pub const OWN_DIM: usize = 24;
/// Actions per walker.
pub const ACT_DIM: usize = 4;
/// Vertices before the terrain's end where the package counts as delivered: success when
/// package x > (terrain_length − SUCCESS_MARGIN) · TERRAIN_STEP.
pub const SUCCESS_MARGIN: usize = TERRAIN_GRASS;
