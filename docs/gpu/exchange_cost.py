"""The one-GPU inputs of the several-GPU cost model (docs/scaling.md): packing a halo's
body velocities into a send buffer and unpacking a received one (Warp kernels, against
the card's copy bandwidth), and the time of one NCCL call on a one-rank communicator
(CuPy's NCCL bindings: the call's fixed cost on this host, no link crossed).

    PYTHONPATH=/tmp/site:$PWD python3 docs/gpu/exchange_cost.py OUT.json
"""

import json
import sys
import time

import numpy as np
import warp as wp

from grainwarp.bench import _median_time, copy_bandwidth


@wp.kernel
def pack(idx: wp.array(dtype=int), v: wp.array(dtype=wp.vec3), w: wp.array(dtype=wp.vec3),
         buf: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    b = idx[i]
    buf[2 * i] = v[b]
    buf[2 * i + 1] = w[b]


@wp.kernel
def unpack(idx: wp.array(dtype=int), buf: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3),
           w: wp.array(dtype=wp.vec3)):
    i = wp.tid()
    b = idx[i]
    v[b] = buf[2 * i]
    w[b] = buf[2 * i + 1]


def timed(fn, dev):
    return _median_time(fn, dev, reps=10)


def main(path):
    dev = wp.get_device("cuda:0")
    bw = copy_bandwidth(dev)
    n_bodies = 10_000_000
    rng = np.random.default_rng(0)
    res = dict(device=dev.name, copy_bandwidth=bw, date=time.strftime("%Y-%m-%d"), pack=[], nccl=[])
    with wp.ScopedDevice(dev):
        v = wp.array(rng.normal(size=(n_bodies, 3)).astype(np.float32), dtype=wp.vec3)
        w = wp.array(rng.normal(size=(n_bodies, 3)).astype(np.float32), dtype=wp.vec3)
        for h in (10_000, 30_000, 100_000, 300_000, 1_000_000):
            # a slab face after a re-sort: a few contiguous runs of bodies (layer by layer)
            runs = np.sort(rng.choice(n_bodies // 200, size=h // 200, replace=False)) * 200
            idx = wp.array((runs[:, None] + np.arange(200)).ravel().astype(np.int32), dtype=int)
            buf = wp.zeros(2 * h, dtype=wp.vec3)
            tp = timed(lambda: wp.launch(pack, h, [idx, v, w, buf]), dev)
            tu = timed(lambda: wp.launch(unpack, h, [idx, buf, v, w]), dev)
            nbytes = h * (4 + 24 + 24)
            res["pack"].append(dict(halo=h, bytes=nbytes, pack_seconds=tp, unpack_seconds=tu,
                                    pack_fraction_of_copy=nbytes / tp / bw, unpack_fraction_of_copy=nbytes / tu / bw))
            print(f"halo {h:8d}: pack {tp * 1e6:7.1f} us ({nbytes / tp / bw:5.1%} of copy), unpack {tu * 1e6:7.1f} us "
                  f"({nbytes / tu / bw:5.1%})", flush=True)
    try:
        import cupy as cp
        from cupy.cuda import nccl

        comm = nccl.NcclCommunicator(1, nccl.get_unique_id(), 0)
        stream = cp.cuda.Stream(non_blocking=True)
        for nbytes in (24 * 10_000, 24 * 100_000, 24 * 1_000_000):
            n = nbytes // 4
            s, r = cp.zeros(n, cp.float32), cp.zeros(n, cp.float32)

            def allreduce():
                comm.allReduce(s.data.ptr, r.data.ptr, n, nccl.NCCL_FLOAT32, nccl.NCCL_SUM, stream.ptr)

            def sendrecv():
                nccl.groupStart()
                comm.send(s.data.ptr, n, nccl.NCCL_FLOAT32, 0, stream.ptr)
                comm.recv(r.data.ptr, n, nccl.NCCL_FLOAT32, 0, stream.ptr)
                nccl.groupEnd()

            row = dict(bytes=nbytes)
            for name, fn in (("allreduce", allreduce), ("sendrecv_self", sendrecv)):
                fn()
                stream.synchronize()
                ts = []
                for _ in range(5):
                    t0 = time.perf_counter()
                    for _ in range(200):
                        fn()
                    stream.synchronize()
                    ts.append((time.perf_counter() - t0) / 200)
                row[name + "_seconds"] = float(np.median(ts))
            res["nccl"].append(row)
            print(f"NCCL one rank, {nbytes / 1e6:.2f} MB: allReduce {row['allreduce_seconds'] * 1e6:.1f} us, "
                  f"send/recv to self {row['sendrecv_self_seconds'] * 1e6:.1f} us", flush=True)
        res["nccl_version"] = int(nccl.get_version())
    except Exception as e:  # noqa: BLE001 - report what the host lacks, keep the packing figures
        res["nccl_error"] = f"{type(e).__name__}: {e}"
        print("NCCL:", res["nccl_error"])
    with open(path, "w") as f:
        json.dump(res, f, indent=1)


if __name__ == "__main__":
    main(sys.argv[1])
