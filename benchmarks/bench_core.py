"""Speed and memory figures of the core (printed, never asserted).

    python benchmarks/bench_core.py

* one training objective evaluation (forward + backward of J_P) on the
  paper's dataset, feature-major network (as shipped) against a batch-major
  torch.nn.Sequential of the same weights;
* the filter on one reference of N samples (projection included), for N up to
  1e6, with its peak traced memory, to show time and memory linear in N;
* one full J_P training with the default options.
"""

from __future__ import annotations

import time
import tracemalloc

import numpy as np
import torch

from pgnn_ffw_ros.core.costs import cost_p
from pgnn_ffw_ros.core.model import Approximator, FeedforwardFilter
from pgnn_ffw_ros.core.signals import Basis
from pgnn_ffw_ros.core.training import TrainingOptions, stack_dataset, train
from pgnn_ffw_ros.scenario import paper_dataset


def timed(fn, repeat=20):
    fn()
    t = time.perf_counter()
    for _ in range(repeat):
        fn()
    return (time.perf_counter() - t) / repeat


def main():
    torch.set_num_threads(1)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
    ds = paper_dataset()
    data = stack_dataset(ds, Basis())
    torch.manual_seed(0)
    net = Approximator(3)
    net.fit_normalisation(data.inputs.numpy())
    theta = torch.zeros(3, dtype=torch.float64, requires_grad=True)

    def step(forward):
        def run():
            loss = cost_p(theta, forward(data.inputs), data, 0.01)
            loss.backward()
        return run

    seq = net.layers
    batch_major = lambda x: seq((x - net.input_mean) / net.input_scale).squeeze(-1)  # noqa: E731
    print(f"J_P forward+backward on {data.n_samples} samples: feature-major {timed(step(net)) * 1e3:.1f} ms, "
          f"batch-major {timed(step(batch_major)) * 1e3:.1f} ms")

    model = FeedforwardFilter(basis=Basis(), sample_rate=1000.0, theta=[0.0, 1.0, 5.0], network=net, cost="p", lam=0.01)
    for n in (10_000, 100_000, 1_000_000):
        r = np.sin(np.linspace(0, 20, n))
        t = timed(lambda: model(r, project_network_output=True), repeat=3)
        tracemalloc.start()
        model(r, project_network_output=True)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        # tracemalloc sees numpy's allocations, not torch's own allocator
        print(f"filter with projection, N = {n:>9,}: {t * 1e3:8.1f} ms, peak numpy memory {peak / 1e6:7.1f} MB "
              f"({peak / n:.0f} B/sample)")

    t = time.perf_counter()
    m = train(ds, options=TrainingOptions(cost="p", seed=0))
    st = m.metadata["training"]
    print(f"J_P training (defaults, seed 0): {time.perf_counter() - t:.1f} s, {st['iterations']} iterations "
          f"({st['stop_reason']}), final loss {st['final_loss']:.3e}")


if __name__ == "__main__":
    main()
