"""Semantic planner benchmark: encoder load time, per-instruction latency, accuracy.

    python benchmarks/planner_speed.py                      # the default EmbeddingPlanner
    python benchmarks/planner_speed.py --backend http --base-url http://127.0.0.1:11434/v1 \
        --model llama3.2                                     # grade a local model server

Latencies are wall-clock on this machine, so each is also given as a ratio to a reference run
in the same process (one encoder forward pass of one short sentence). Accuracy is over the
labelled instruction set in `hwm_agents.semantic.evaluation` (dev and held-out splits).
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path


def _ms(seconds: float) -> str:
    return f"{1000 * seconds:.1f} ms"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--backend", choices=["embedding", "http", "uniform"], default="embedding")
    parser.add_argument("--base-url")
    parser.add_argument("--model")
    parser.add_argument("--timeout", type=float, default=30.0)
    parser.add_argument("--loads", type=int, default=5, help="encoder loads to time")
    parser.add_argument("--json", type=Path, help="also write the results to this file")
    args = parser.parse_args(argv)
    if args.backend == "http" and not (args.base_url and args.model):
        parser.error("--backend http needs --base-url and --model")

    start = time.perf_counter()
    import torch

    torch_import = time.perf_counter() - start

    from hwm_agents.experts import library_cards
    from hwm_agents.semantic import EmbeddingPlanner, make_planner
    from hwm_agents.semantic.encoder import MiniLMEncoder, model_directory
    from hwm_agents.semantic.evaluation import accuracy_table, evaluate, format_table

    folder = model_directory()
    loads = []
    for _ in range(args.loads):
        start = time.perf_counter()
        encoder = MiniLMEncoder(folder)
        loads.append(time.perf_counter() - start)

    reference_text = ["Walk forward at a steady pace."]
    encoder.encode(reference_text)
    refs = []
    for _ in range(50):
        start = time.perf_counter()
        encoder.encode(reference_text)
        refs.append(time.perf_counter() - start)
    reference = statistics.median(refs)

    cards = library_cards()
    if args.backend == "embedding":
        planner = EmbeddingPlanner(encoder=encoder)
    elif args.backend == "http":
        planner = make_planner(
            "http",
            base_url=args.base_url,
            model=args.model,
            timeout=args.timeout,
            fallback=EmbeddingPlanner(encoder=encoder),
        )
    else:
        planner = make_planner("uniform")
    start = time.perf_counter()
    planner.weights("Stand still.", cards)  # embeds the cards once (the planner caches them)
    first_call = time.perf_counter() - start

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        results = evaluate(planner, cards)  # every clause is new to the cache: cold latency
        warm = evaluate(planner, cards)  # the same instructions again: cached embeddings
    fallbacks = len(caught)
    cold = sorted(r.seconds for r in results)
    warm_s = sorted(r.seconds for r in warm)
    composite = sorted(r.seconds for r in results if r.item.category == "composite")

    def summary(values: list[float]) -> dict[str, float]:
        return {
            "median_s": statistics.median(values),
            "p90_s": values[int(0.9 * (len(values) - 1))],
            "max_s": values[-1],
        }

    report = {
        "backend": args.backend,
        "machine": f"{platform.processor() or platform.machine()}, "
        f"torch {torch.__version__}, {torch.get_num_threads()} threads",
        "torch_import_s": torch_import,
        "encoder_load_s": {"first": loads[0], "median": statistics.median(loads)},
        "reference_encode_one_sentence_s": reference,
        "first_call_s": first_call,
        "plan_cold": summary(cold),
        "plan_cold_composite": summary(composite),
        "plan_warm": summary(warm_s),
        "instructions": len(results),
        "fallbacks": fallbacks,
        "accuracy": accuracy_table(results),
    }

    print(f"planner benchmark — backend {args.backend} — {report['machine']}")
    print(f"torch import                 {_ms(torch_import)} (not part of the encoder load)")
    print(
        f"encoder load                 first {_ms(loads[0])}, median of {args.loads} "
        f"{_ms(statistics.median(loads))}"
    )
    print(f"reference: encode 1 sentence {_ms(reference)}")
    print(f"first call (embeds cards)    {_ms(first_call)}")
    for label, values in [
        ("plan(), new instruction", cold),
        ("plan(), composite only", composite),
        ("plan(), repeated", warm_s),
    ]:
        s = summary(values)
        print(
            f"{label:<28} median {_ms(s['median_s'])} ({s['median_s'] / reference:.1f}x ref), "
            f"p90 {_ms(s['p90_s'])}, max {_ms(s['max_s'])}"
        )
    if fallbacks:
        print(f"{fallbacks} plan() calls fell back to the embedding planner")
    print(f"\naccuracy over {len(results)} labelled instructions:")
    print(format_table(report["accuracy"]))
    misses = [r for r in results if False in (r.top1_correct, r.plan_correct, r.flag_correct)]
    for r in misses:
        print(
            f"  miss [{r.item.split}/{r.item.category}] {r.item.text!r}: top-1 {r.top1}, "
            f"plan {r.signature}, low_confidence {r.low_confidence}"
        )
    if args.json:
        args.json.write_text(json.dumps(report, indent=2, default=list))
    return 0


if __name__ == "__main__":
    sys.exit(main())
