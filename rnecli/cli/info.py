"""``rnecli info``: a robot file's joints, links, masses, limits and model warnings, as tables on
standard output (SI units and radians, as the model holds them)."""

from __future__ import annotations

import click

from .options import FilePath, params_option


def _fmt_limit(value, unit):
    import math
    return "-" if not math.isfinite(value) else f"{value:g} {unit}"


@click.command()
@click.argument("robot", type=FilePath(dir_okay=False))
@params_option()
def info(robot, params):
    """Describe ROBOT (a .urdf or DH .toml): joints, links, masses, limits and model warnings.

    The joint names are the ones trajectory columns must use ('position/<joint>'); the link
    names (bodies and kept fixed frames) are the ones --wrench and payloads take. Warnings flag
    physically impossible data (non-positive mass on a moving body, an inertia that is not
    positive definite or breaks the triangle inequality, zero-length axes, limits of 0);
    `torques`, `retime` and `batch` print them too.

    \b
    Examples:
      rnecli info arm.urdf
      rnecli info puma560.toml --params payload.toml   # with the overrides and payloads applied
    """
    from ..loaders import load_robot

    model = load_robot(robot, params)
    echo = click.echo
    echo(f"robot: {model.name}  ({robot})")
    echo(f"base link: {model.base_link}")
    echo(f"degrees of freedom: {model.dof}  (moving joints: {model.n_joints})")
    echo(f"total mass: {model.total_mass:.6g} kg  (moving: {model.mass.sum():.6g} kg, fixed to base: "
         f"{model.base_mass:.6g} kg)")
    echo("")
    rows = []
    for i, name in enumerate(model.joint_names):
        prismatic = model.is_prismatic[i]
        unit = "m" if prismatic else "rad"
        parent = model.base_link if model.parent[i] < 0 else model.link_names[model.parent[i]]
        lo, hi = model.lower[i], model.upper[i]
        rng = "-" if not (abs(lo) < float("inf") or abs(hi) < float("inf")) else f"[{lo:g}, {hi:g}] {unit}"
        kind = model.joint_kinds[i] + ("*" if model.mimic_master[i] >= 0 else "")
        rows.append((name, kind, " ".join(f"{a:+.3f}" for a in model.axis[i]),
                     f"{parent} -> {model.link_names[i]}", rng,
                     _fmt_limit(model.velocity_limit[i], unit + "/s"),
                     _fmt_limit(model.effort_limit[i], "N" if prismatic else "N·m"),
                     f"{model.damping[i]:.4g}", f"{model.friction[i]:.4g}"))
    titles = ("joint", "type", "axis", "parent -> child", "range", "velocity", "effort", "damping", "friction")
    widths = [max(len(r[c]) for r in [titles, *rows]) for c in range(len(titles))]  # long names stay aligned
    header = "  ".join(t.ljust(w) for t, w in zip(titles, widths)).rstrip()
    echo(header)
    echo("-" * len(header))
    for row in rows:
        echo("  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip())
    for m in range(model.n_joints):
        if model.mimic_master[m] >= 0:
            echo(f"* {model.joint_names[m]} mimics {model.joint_names[model.mimic_master[m]]}: "
                 f"q = {model.mimic_multiplier[m]:g}·q_master + {model.mimic_offset[m]:g}")
    echo("")
    bodies = [(f"{model.link_names[i]} ({name})", f"{model.mass[i]:.5g}", " ".join(f"{c:+.4f}" for c in model.com[i]))
              for i, name in enumerate(model.joint_names)]
    titles = ("body (moved by joint)", "mass kg", "com in body frame (m)")
    widths = [max(len(r[c]) for r in [titles, *bodies]) for c in range(3)]
    for row in [titles, *bodies]:
        echo(f"{row[0]:<{widths[0]}}  {row[1]:>{widths[1]}}  {row[2]:>{widths[2]}}")
    fixed = [f"{link} (on {model.base_link if frame.body < 0 else model.link_names[frame.body]})"
             for link, frame in model.frames.items() if link not in model.link_names and link != model.base_link]
    if fixed:  # merged fixed links: no body of their own, but --wrench and payloads can name them
        echo(f"fixed frames (for --wrench and payloads): {', '.join(fixed)}")
    echo("")
    if model.warnings:
        echo(f"warnings ({len(model.warnings)}):")
        for warning in model.warnings:
            echo(f"  - {warning}")
    else:
        echo("warnings: none")
