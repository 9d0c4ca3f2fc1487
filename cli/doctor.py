"""doctor: what this machine can do and what v2c-data will choose (thin over v2c_data.doctor)."""

from __future__ import annotations

import json

import click
from rich.markup import escape
from rich.table import Table

from .common import console


def _yes(v) -> str:
    return "[green]yes[/]" if v else ("[red]no[/]" if v is False else "[dim]not tried[/]")


@click.command("doctor")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@click.option(
    "--bench",
    is_flag=True,
    help="Also time ResNet50 at each precision, --bench-seconds in all (a "
    "precision too slow for its share is timed by one frame, marked rough).",
)
@click.option(
    "--bench-seconds",
    default=5.0,
    show_default=True,
    type=click.FloatRange(min=0.5),
    help="Seconds the --bench micro-benchmark may take in all (per device).",
)
def doctor_cmd(as_json, bench, bench_seconds):
    """Show what this machine can do and what v2c-data will choose on it.

    CPU model and the flags that matter (AVX-512, AVX512-BF16, AMX), the torch build and
    threads, GPUs, the precision `auto` picks and why, the video codecs OpenCV can really
    encode and decode here (each tried on a tiny file in a temporary folder), Java for
    METEOR, the POS-tagger models installed and pretrained CNN weights in torch's cache.
    Nothing is downloaded.

    \b
    Example:
      v2c-data doctor
      v2c-data doctor --bench
      v2c-data doctor --json > machine.json
    """
    from v2c_data.doctor import diagnose

    r = diagnose(bench=bench, bench_seconds=bench_seconds)
    if as_json:
        click.echo(json.dumps(r, indent=2))
        return
    cpu, t = r["cpu"], r["torch"]
    m = Table(title="machine", show_header=False, title_justify="left")
    m.add_row("CPU", escape(f"{cpu['model']} ({cpu['arch']}, {cpu['cores']} usable cores)"))
    m.add_row("CPU flags", escape(", ".join(cpu["flags"]) or "none of note"))
    m.add_row(
        "bf16 units", escape(", ".join(cpu["bf16_units"]) or "none") + f" [dim](from {escape(cpu['bf16_source'])})[/]"
    )
    m.add_row(
        "torch",
        escape(
            f"{t.get('version')} ({t.get('build')}), {t.get('threads')} threads, CPU kernels {t.get('cpu_capability')}"
        )
        if t
        else "[red]not installed[/]",
    )
    m.add_row(
        "GPUs",
        escape(
            "; ".join(
                f"{g['name']} ({g['memory_gib']} GiB, sm {g['capability']}, bf16 {'yes' if g['bf16'] else 'no'})"
                for g in r["gpus"]
            )
            or "none"
        ),
    )
    for p in r["precision_auto"]:
        m.add_row(f"auto precision ({p['device']})", f"[bold]{p['precision']}[/]: {escape(p['reason'])}")
    cv = r["opencv"]
    m.add_row(
        "OpenCV",
        escape(
            f"{cv['version']}, FFmpeg {'yes' if cv['ffmpeg'] else 'no'}, writers {', '.join(cv['writer_backends'])}"
        ),
    )
    j = r["java"]
    m.add_row("Java (METEOR)", escape(j["version"] or "") if j["found"] else f"[red]not found[/] {escape(j['note'])}")
    tg = r["taggers"]
    m.add_row(
        "POS taggers",
        escape(
            "; ".join(
                f"{b['tagger']} {b['model']}: "
                f"{'installed ' + str(b['version'] or '') if b['installed'] else 'not installed'}"
                for b in tg["backends"]
            )
        )
        + f" [dim](auto: {tg['auto']})[/]",
    )
    w = [f"{f['cnn']} {f['weights']}" for f in r["cnn_weights"]["files"] if f["present"]]
    m.add_row("CNN weights", escape(", ".join(w) or f"none in {r['cnn_weights']['cache']}"))
    console.print(m)
    c = Table(title="video codecs (a tiny file written and read back here)", title_justify="left")
    for col in ("codec", "fourcc", "encode", "decode", "note"):
        c.add_column(col)
    for x in r["codecs"]:
        c.add_row(x["name"], escape(x["fourcc"] or "-"), _yes(x["encode"]), _yes(x["decode"]), escape(x["note"]))
    console.print(c)
    if bench:
        b = Table(title="ResNet50 micro-benchmark (random weights)", title_justify="left")
        for col in ("device", "precision", "input", "batch", "frames/s", "x fp32"):
            b.add_column(col, justify="right")
        for x in r["bench"]:
            b.add_row(
                x["device"],
                x["precision"] + (" (emulated)" if x.get("emulated") else ""),
                str(x["input"]),
                str(x["batch"]),
                f"{x['frames_per_s']:.1f}" + (" (rough)" if x.get("rough") else ""),
                f"{x['x_fp32']:.2f}" if x["x_fp32"] else "-",
            )
        console.print(b)
    for n in r["notes"]:
        console.print(f"[cyan]note:[/] {escape(n)}", highlight=False)
