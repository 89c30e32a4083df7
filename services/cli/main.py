"""`grip`: the one command line of the platform."""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(help="GRIP: physics-based motion capture from four wearables.",
                  no_args_is_help=True, add_completion=False)
train_app = typer.Typer(help="Train the networks.", no_args_is_help=True)
eval_app = typer.Typer(help="Score the networks on held-out data.", no_args_is_help=True)
bench_app = typer.Typer(help="Benchmarks (they measure and print).", no_args_is_help=True)
app.add_typer(train_app, name="train")
app.add_typer(eval_app, name="eval")
app.add_typer(bench_app, name="bench")


def _weights(name: str) -> Path:
    from services.settings import get_settings

    return get_settings().weights_dir / name


@app.command()
def humanoid(
    height: float = typer.Option(1.75, help="subject height, m"),
    mass: float = typer.Option(70.0, help="subject mass, kg"),
    out: Path = typer.Option(..., help="MJCF file to write"),
) -> None:
    """Write the subject-scaled MuJoCo humanoid (MJCF)."""
    from services.body.humanoid import build_mjcf

    try:
        xml = build_mjcf(height, mass)
    except ValueError as e:
        typer.echo(f"error: {e}", err=True)
        raise typer.Exit(2) from e
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(xml)
    typer.echo(f"wrote {out}")


@app.command()
def synth(
    out: Path = typer.Option(..., help="directory for the session files"),
    sequences: int = typer.Option(8, min=1, help="number of sequences"),
    seconds: float = typer.Option(10.0, min=1.0, help="length of each sequence, s"),
    seed: int = typer.Option(0, help="random seed (the output is deterministic in it)"),
    noise: bool = typer.Option(True, help="apply the sensor noise model"),
    workers: int = typer.Option(0, help="processes (0: one per core)"),
) -> None:
    """Synthesise sessions with exact ground truth from procedural motion."""
    from services.sensors.dataset import synthesize

    paths = synthesize(out, sequences=sequences, seconds=seconds, seed=seed, noise=noise,
                       workers=workers or None)
    typer.echo(f"wrote {len(paths)} sessions to {out}")


@app.command()
def validate(
    file: Path = typer.Argument(..., help="session file (.npz or .csv)"),
    as_json: bool = typer.Option(False, "--json", help="print the problems as JSON"),
) -> None:
    """Check a session file against format v1; exit 0 when valid, 2 when not."""
    from services.sensors.format import load_and_validate

    problems = load_and_validate(file)
    if as_json:
        typer.echo(json.dumps({"file": str(file), "valid": not problems,
                               "problems": [p.model_dump() for p in problems]}, indent=2))
    elif problems:
        typer.echo(f"{file}: {len(problems)} problem(s)")
        for p in problems:
            typer.echo(f"  {p.field}: {p.problem}")
    else:
        typer.echo(f"{file}: valid")
    raise typer.Exit(2 if problems else 0)


@app.command()
def process(
    session: Path = typer.Argument(..., help="session file (.npz or .csv)"),
    out: Path = typer.Option(..., help="RESULT.npz to write"),
    video: Path = typer.Option(None, help="also render the preview video (MP4) here"),
) -> None:
    """Run the whole estimation on a session and write RESULT.npz (and the preview video)."""
    from services.pipeline import process as run_pipeline
    from services.pipeline import render_result, use_torch_threads
    from services.sensors.format import SessionInvalid

    def show(stage: str, p: float) -> None:
        typer.echo(f"{p:4.0%} {stage}")

    use_torch_threads()  # a worker sets its own (one)

    try:
        result = run_pipeline(session, on_progress=show)
    except SessionInvalid as e:
        typer.echo(f"{session}: {len(e.problems)} problem(s)", err=True)
        for p in e.problems:
            typer.echo(f"  {p.field}: {p.problem}", err=True)
        raise typer.Exit(2) from e
    result.save(out)
    typer.echo(f"wrote {out} ({result.arrays['root_pos'].shape[0]} frames)")
    if video is not None:  # the render stage, after RESULT.npz is safely written
        from services.render.gl import RenderUnavailable

        try:
            timing = render_result(result.arrays, video, on_progress=show)
        except (ValueError, RenderUnavailable) as e:
            typer.echo(f"error: rendering {video}: {e}", err=True)
            raise typer.Exit(1) from e
        typer.echo(f"wrote {video} (rendered in {timing['render']:.1f} s)")


@train_app.command("kinematics")
def train_kinematics(
    data: Path = typer.Option(..., help="directory of synthetic sessions with truth"),
    out: Path = typer.Option(Path("services/weights/kinematics.pt"), help="weights to write"),
    minutes: float = typer.Option(85.0, help="wall-clock training budget"),
    mask_insoles: bool = typer.Option(False, help="ablation: train without insole inputs"),
    threads: int = typer.Option(2, help="torch threads"),
    seed: int = typer.Option(0),
    manifest_name: str = typer.Option("", help="manifest entry (default: from the file name)"),
    init_from: Path = typer.Option(None, help="fine-tune from these KinematicsNet weights"),
    lr: float = typer.Option(1e-3, help="stage pre-training learning rate"),
    finetune_lr: float = typer.Option(3e-4, help="joint fine-tuning learning rate"),
    pretrain_share: float = typer.Option(0.6, help="share of the budget for pre-training"),
    epoch_frames: int = typer.Option(0, help="training frames per epoch (0: one pass)"),
) -> None:
    """Pre-train each KinematicsNet stage, then fine-tune jointly; resumable."""
    from services.kinematics.train import TrainConfig, train

    cfg = TrainConfig(minutes=minutes, mask_insoles=mask_insoles, threads=threads, seed=seed,
                      init_from=str(init_from or ""), lr=lr, finetune_lr=finetune_lr,
                      pretrain_share=pretrain_share, epoch_frames=epoch_frames)
    summary = train(data, out, cfg, manifest_name=manifest_name or out.stem)
    typer.echo(json.dumps({"out": str(out), "epochs": summary["epochs"],
                           "wall_time_min": summary["wall_time_min"],
                           "validation": summary["validation"]}, indent=2))


@train_app.command("dynamics")
def train_dynamics(
    data: Path = typer.Option(..., help="directory of synthetic sessions with truth"),
    out: Path = typer.Option(None, help="weights to write (default: services/weights/"
                                        "dynamics.pt on the PD base, dynamics_qp.pt on the QP "
                                        "base)"),
    minutes: float = typer.Option(120.0, help="wall-clock budget of this run"),
    sequences: int = typer.Option(64, help="training sessions used"),
    envs: int = typer.Option(64, help="parallel environments"),
    workers: int = typer.Option(2, help="environment processes"),
    horizon: int = typer.Option(32, help="PPO rollout length"),
    max_iterations: int = typer.Option(0, help="stop after this many PPO iterations (0: none)"),
    kinematics: Path = typer.Option(None, help="frozen KinematicsNet (default: shipped)"),
    seed: int = typer.Option(0),
    init_from: Path = typer.Option(None, help="warm start a fresh run from this DynamicsNet "
                                              "file (policy, normaliser, discriminator)"),
    target_kl: float = typer.Option(0.01, help="PPO step-size target (approx KL)"),
    lr: float = typer.Option(1e-4, help="initial learning rate (adapted towards target_kl); "
                                        "a warm start wants the lr its source ended at"),
    velocity_lead: bool = typer.Option(True, help="base targets lead by (kd / kp) · the "
                                                  "estimate's joint rates"),
    odometry: bool = typer.Option(True, help="references with the foot-IMU odometry fusion"),
    fall_distance: float = typer.Option(1.0, help="terminate when a body is this far from the "
                                                  "truth, m"),
    min_root_height: float = typer.Option(0.5, help="terminate when the pelvis is this low, m"),
    anchor_xy: bool = typer.Option(True, help="imitation positions and the termination "
                                              "distance ignore the horizontal drift from the "
                                              "truth"),
    root_vel_reward: bool = typer.Option(True, help="reward the pelvis's horizontal velocity "
                                                    "(rewards.ROOT_VEL_WEIGHTS)"),
    update_threads: int = typer.Option(2, help="torch threads of the PPO update (the env "
                                               "workers idle meanwhile)"),
    base: str = typer.Option("pd", help="the base under the policy: 'pd' (PD targets + "
                                        "balance feedforward) or 'qp' (the whole-body QP; "
                                        "a new lineage, --velocity-lead does not apply)"),
) -> None:
    """Train DynamicsNet with PPO + AMP on vectorised MuJoCo environments; resumable."""
    from services.dynamics.env import BaseControl
    from services.dynamics.train import DynamicsTrainConfig, train

    if base not in ("pd", "qp"):
        typer.echo(f"error: --base {base!r} is not 'pd' or 'qp'", err=True)
        raise typer.Exit(2)
    out = out or Path("services/weights/" + ("dynamics_qp.pt" if base == "qp" else
                                             "dynamics.pt"))
    settings = dict(sequences=sequences, envs=envs, workers=workers, horizon=horizon,
                    minutes=minutes, max_iterations=max_iterations, seed=seed,
                    init_from=str(init_from or ""), target_kl=target_kl, lr=lr,
                    odometry=odometry, fall_distance=fall_distance,
                    min_root_height=min_root_height, anchor_xy=anchor_xy,
                    root_vel_reward=root_vel_reward, update_threads=update_threads)
    cfg = (DynamicsTrainConfig.qp_base(**settings) if base == "qp" else
           DynamicsTrainConfig(control=BaseControl(velocity_lead=velocity_lead), **settings))
    summary = train(data, out, cfg, kinematics or _weights("kinematics.pt"),
                    manifest_name=None if out.parent.resolve() != _weights("").resolve()
                    else out.stem)
    typer.echo(json.dumps({"out": str(out), "iterations": summary["iterations"],
                           "samples": summary["samples"], "last": summary["last_log"]},
                          indent=2))


@eval_app.command("kinematics")
def eval_kinematics(
    data: Path = typer.Option(..., help="directory of held-out sessions with truth"),
    as_json: bool = typer.Option(False, "--json"),
    weights: Path = typer.Option(None, help="checkpoint (default: the shipped one)"),
    ablation: Path = typer.Option(None, help="insole-masked checkpoint (default: shipped)"),
    record: bool = typer.Option(False, help="store the figures in the weights manifest"),
) -> None:
    """KinematicsNet accuracy, with the pressure ablation side by side."""
    from services.kinematics.evaluate import evaluate
    from services.kinematics.infer import load_model

    files = sorted(data.glob("*.npz"))
    rows = {"with_insoles": evaluate(files, load_model(weights or _weights("kinematics.pt")))}
    abl = ablation or _weights("kinematics_nopressure.pt")
    if abl.exists():
        rows["insoles_masked"] = evaluate(files, load_model(abl))
    if record:
        from services.weights.manifest import update_entry

        names = {"with_insoles": "kinematics", "insoles_masked": "kinematics_nopressure"}
        for key, row in rows.items():
            update_entry(_weights(""), names[key], {"evaluation": {"data": str(data), **row}})
    if as_json:
        typer.echo(json.dumps(rows["with_insoles"] | {"ablation": rows.get("insoles_masked")},
                              indent=2))
        return
    keys = ["lp_mpjpe_mm", "fp_mpjpe_mm", "mpjre_deg", "kv_err_mps", "drift_10s_m"]
    typer.echo(f"{'model':<16}" + "".join(f"{k:>14}" for k in keys))
    for name, r in rows.items():
        typer.echo(f"{name:<16}" + "".join(f"{r[k]:>14.3f}" for k in keys))
    typer.echo(f"({rows['with_insoles']['sequences']} sequences, "
               f"{rows['with_insoles']['frames']} frames)")


@eval_app.command("dynamics")
def eval_dynamics(
    data: Path = typer.Option(..., help="directory of unseen sessions with truth"),
    as_json: bool = typer.Option(False, "--json"),
    rows: str = typer.Option("abqcd", help="rows to compute (a, b, q = b′ the QP base, "
                             "o = the QP base on the true kinematics, c, d)"),
    markdown_out: Path = typer.Option(None, "--markdown", help="also write the table here"),
    workers: int = typer.Option(2, help="processes"),
    record: bool = typer.Option(False, help="store the figures in the weights manifest"),
) -> None:
    """The DynamicsNet evaluation table: kinematic baseline, PD base, QP base, QP base on the
    truth, the shipped QP-base policy, that policy without insoles."""
    from services.dynamics.evaluate import Models, evaluate, markdown
    from services.dynamics.rollout import DynamicsNet
    from services.kinematics.infer import load_model

    masked = _weights("kinematics_nopressure.pt")
    models = Models(kinematics=load_model(_weights("kinematics.pt")),
                    kinematics_masked=load_model(masked) if masked.exists() else None,
                    dynamics=DynamicsNet.load(_weights("dynamics_qp.pt"), wbc=True),
                    pd_only=DynamicsNet.load(_weights("dynamics.pt"), zero_residual=True),
                    qp_base=DynamicsNet.load(_weights("dynamics.pt"), zero_residual=True,
                                             wbc=True))
    table = evaluate(sorted(data.glob("*.npz")), models, rows, workers)
    md = markdown(table)
    if record:
        from services.weights.manifest import update_entry

        update_entry(_weights(""), "dynamics_qp", {"evaluation": {"data": str(data), **table}})
    if markdown_out:
        markdown_out.write_text(md + "\n")
    typer.echo(json.dumps(table, indent=2) if as_json else md)


@bench_app.command("dynamics")
def bench_dynamics(
    qp: bool = typer.Option(False, "--qp", help="the whole-body QP base (zero residual)"),
) -> None:
    """DynamicsNet rollout real-time factor on one core (median of 5)."""
    from services.dynamics.bench import bench
    from services.dynamics.rollout import DynamicsNet
    from services.kinematics.infer import load_model

    net = DynamicsNet.load(_weights("dynamics.pt"), zero_residual=qp, wbc=qp)
    r = bench(net, load_model(_weights("kinematics.pt")))
    where = f"; QP build + solve {100 * r['qp_share']:.0f} % of the time" if qp else ""
    typer.echo(f"rollout{' (QP base)' if qp else ''}: {r['realtime_factor']:.1f}x real time "
               f"({r['frames_per_s']:.0f} frames/s, {r['seconds']:.0f} s session, one core"
               f"{where}); by CPU time {r['cpu_realtime_factor']:.1f}x ({r['cpu_s']:.3f} s)")


@bench_app.command("kinematics")
def bench_kinematics(weights: Path = typer.Option(None)) -> None:
    """KinematicsNet frames/s on one core, whole-sequence and frame-by-frame."""
    from services.kinematics.bench import bench
    from services.kinematics.infer import load_model

    r = bench(load_model(weights or _weights("kinematics.pt")))
    typer.echo(f"whole-sequence: {r['whole_sequence_fps']:.0f} frames/s; "
               f"frame-by-frame: {r['frame_by_frame_fps']:.0f} frames/s (one core)")


def _register_extensions() -> None:
    from services.cli.analysis import register as register_analysis
    from services.cli.bench import register as register_bench
    from services.cli.platform import register as register_platform
    from services.cli.render import register as register_render

    register_analysis(app)
    register_platform(app)
    register_render(app)
    register_bench(app)


_register_extensions()

if __name__ == "__main__":
    app()
