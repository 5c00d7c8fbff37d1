"""Write ``littledog.urdf`` from the figures in the project's model notes.

The four legs share one template, so they cannot drift apart; ``test_model.py``
checks that the committed URDF equals this script's output.

Choices (documented here and in the URDF header):
- right-hind hip pitch origin: the source's (0, -0.0207, 0) is treated as a slip;
  the symmetric (0, -0.0236, 0) is used for all four legs.
- shank: the source's capsule (radius 0.012, length 0.09) becomes a cylinder of the
  capsule's straight part (0.09 - 2 x 0.012 = 0.066 m), because pinocchio's URDF parser
  (urdfdom) cannot read capsules; on flat ground only the foot spheres touch.
- effort limit 3.0 N m and velocity limit 12 rad/s per joint (the source gives
  none); about 8x the standing knee torque, enforced by the simulator.
- each foot is a fixed-joint link ``<leg>_foot`` at the sphere centre, with a
  negligible mass so that every simulator keeps it as a link (not merged).

Usage: python urdf/make_littledog_urdf.py > urdf/littledog.urdf
"""

from __future__ import annotations

import sys

BODY_MASS = 1.800
BODY_INERTIA = (0.001625, 0.009178, 0.008794)
BODY_BOX = (0.20, 0.08, 0.05)
HIP_MASS, HIP_COM_Y, HIP_INERTIA = 0.0623, 0.0029, (0.000004, 0.000015, 0.000015)
UPPER_MASS, UPPER_COM_Z, UPPER_INERTIA = 0.1279, -0.0166, (0.000082, 0.000089, 0.000015)
LOWER_MASS, LOWER_COM_Z, LOWER_INERTIA = 0.0464, -0.0202, (0.000038, 0.000035, 0.000004)
HIP_ROLL_X, HIP_ROLL_Y = 0.101, 0.03625
HIP_PITCH_Y = 0.0236
UPPER_LENGTH = 0.0751
FOOT_X, FOOT_Z, FOOT_RADIUS = 0.0265, -0.0985, 0.0103
SHANK_Z, SHANK_RADIUS, SHANK_TOTAL_LENGTH = -0.048, 0.012, 0.09
THIGH_RADIUS = 0.010
HIP_ROLL_LIMIT = 0.6
PITCH_LIMITS = {"front": (-3.5, 2.4), "hind": (-2.4, 3.5)}
KNEE_LIMITS = {"front": (-3.1, 1.0), "hind": (-1.0, 3.1)}
EFFORT_LIMIT = 3.0
VELOCITY_LIMIT = 12.0
JOINT_DAMPING = 0.0
FOOT_MASS = 1e-6
FOOT_INERTIA = 1e-12
LEGS = ("lf", "rf", "lh", "rh")


def _inertial(mass: float, com: tuple[float, float, float], diag: tuple[float, float, float]) -> str:
    ixx, iyy, izz = diag
    return (
        f'    <inertial>\n      <origin xyz="{com[0]:g} {com[1]:g} {com[2]:g}" rpy="0 0 0"/>\n'
        f'      <mass value="{mass:g}"/>\n'
        f'      <inertia ixx="{ixx:g}" ixy="0" ixz="0" iyy="{iyy:g}" iyz="0" izz="{izz:g}"/>\n'
        "    </inertial>\n"
    )


def _shape(tag: str, geometry: str, xyz: tuple[float, float, float], material: str = "") -> str:
    mat = f'      <material name="{material}"/>\n' if material and tag == "visual" else ""
    return (
        f"    <{tag}>\n      <origin xyz=\"{xyz[0]:g} {xyz[1]:g} {xyz[2]:g}\" rpy=\"0 0 0\"/>\n"
        f"      <geometry>{geometry}</geometry>\n{mat}    </{tag}>\n"
    )


def _both(geometry: str, xyz: tuple[float, float, float], material: str) -> str:
    return _shape("visual", geometry, xyz, material) + _shape("collision", geometry, xyz)


def _joint(name: str, kind: str, parent: str, child: str, xyz: tuple[float, float, float],
           axis: str = "", limits: tuple[float, float] | None = None) -> str:
    body = (
        f'  <joint name="{name}" type="{kind}">\n    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
        f'    <origin xyz="{xyz[0]:g} {xyz[1]:g} {xyz[2]:g}" rpy="0 0 0"/>\n'
    )
    if kind == "revolute":
        assert limits is not None
        body += (
            f'    <axis xyz="{axis}"/>\n'
            f'    <limit lower="{limits[0]:g}" upper="{limits[1]:g}" effort="{EFFORT_LIMIT:g}" '
            f'velocity="{VELOCITY_LIMIT:g}"/>\n'
            f'    <dynamics damping="{JOINT_DAMPING:g}" friction="0"/>\n'
        )
    return body + "  </joint>\n"


def _leg(leg: str) -> str:
    side = 1.0 if leg[0] == "l" else -1.0
    end = "front" if leg[1] == "f" else "hind"
    fore = 1.0 if end == "front" else -1.0
    shank_x = -fore * FOOT_X  # front knees point backwards, hind knees forwards
    cyl = SHANK_TOTAL_LENGTH - 2.0 * SHANK_RADIUS
    out = _joint(f"{leg}_hip_roll", "revolute", "body", f"{leg}_hip",
                 (fore * HIP_ROLL_X, side * HIP_ROLL_Y, 0.0), "1 0 0", (-HIP_ROLL_LIMIT, HIP_ROLL_LIMIT))
    out += f'  <link name="{leg}_hip">\n' + _inertial(HIP_MASS, (0.0, side * HIP_COM_Y, 0.0), HIP_INERTIA)
    out += _shape("visual", '<box size="0.02 0.02 0.02"/>', (0.0, side * HIP_COM_Y, 0.0), "grey") + "  </link>\n"
    out += _joint(f"{leg}_hip_pitch", "revolute", f"{leg}_hip", f"{leg}_upper_leg",
                  (0.0, side * HIP_PITCH_Y, 0.0), "0 1 0", PITCH_LIMITS[end])
    out += f'  <link name="{leg}_upper_leg">\n' + _inertial(UPPER_MASS, (0.0, 0.0, UPPER_COM_Z), UPPER_INERTIA)
    thigh = f'<cylinder radius="{THIGH_RADIUS:g}" length="{UPPER_LENGTH:g}"/>'
    out += _both(thigh, (0.0, 0.0, -UPPER_LENGTH / 2.0), "blue") + "  </link>\n"
    out += _joint(f"{leg}_knee", "revolute", f"{leg}_upper_leg", f"{leg}_lower_leg",
                  (0.0, 0.0, -UPPER_LENGTH), "0 1 0", KNEE_LIMITS[end])
    out += f'  <link name="{leg}_lower_leg">\n' + _inertial(LOWER_MASS, (0.0, 0.0, LOWER_COM_Z), LOWER_INERTIA)
    shank = f'<cylinder radius="{SHANK_RADIUS:g}" length="{cyl:g}"/>'
    out += _both(shank, (shank_x, 0.0, SHANK_Z), "grey") + "  </link>\n"
    out += _joint(f"{leg}_foot_joint", "fixed", f"{leg}_lower_leg", f"{leg}_foot", (shank_x, 0.0, FOOT_Z))
    out += f'  <link name="{leg}_foot">\n'
    out += _inertial(FOOT_MASS, (0.0, 0.0, 0.0), (FOOT_INERTIA,) * 3)
    out += _both(f'<sphere radius="{FOOT_RADIUS:g}"/>', (0.0, 0.0, 0.0), "black") + "  </link>\n"
    return out


def make_urdf() -> str:
    """The whole URDF text."""
    head = (
        '<?xml version="1.0"?>\n'
        "<!-- LittleDog quadruped. Generated by urdf/make_littledog_urdf.py; do not edit by hand.\n"
        "     Right-hind hip pitch origin uses the symmetric 0.0236 m (the source's 0.0207 is taken as a slip).\n"
        f"     Effort {EFFORT_LIMIT:g} N m and velocity {VELOCITY_LIMIT:g} rad/s limits are the project's choice. -->\n"
        '<robot name="littledog">\n'
        '  <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>\n'
        '  <material name="blue"><color rgba="0.2 0.3 0.8 1"/></material>\n'
        '  <material name="black"><color rgba="0.1 0.1 0.1 1"/></material>\n'
        '  <link name="body">\n'
    )
    box = f'<box size="{BODY_BOX[0]:g} {BODY_BOX[1]:g} {BODY_BOX[2]:g}"/>'
    head += _inertial(BODY_MASS, (0.0, 0.0, 0.0), BODY_INERTIA) + _both(box, (0.0, 0.0, 0.0), "grey")
    head += "  </link>\n"
    return head + "".join(_leg(leg) for leg in LEGS) + "</robot>\n"


if __name__ == "__main__":
    sys.stdout.write(make_urdf())
