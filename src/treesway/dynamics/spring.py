"""The spring method (the earlier method, §2.1, the baseline): quasi-static
Hooke springs, ``D = P / k``, under a *horizontal* drag load plus a 1/f^beta
noise load per branch."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from treesway import seeds
from treesway.dynamics import kernels
from treesway.model import TreeModel
from treesway.noise import NoiseBank
from treesway.threads import tree_threads
from treesway.wind import WindField

from .aero import failure
from .pack import Packed, wind_frame
from .params import DynamicsParams
from .state import State, rest_state

F64 = NDArray[np.float64]


class SpringMethod:
    """One quasi-static pose per frame, all trees in parallel."""

    def __init__(self, model: TreeModel, wind: WindField, params: DynamicsParams, packed: Packed, seed: int):
        self.model, self.wind, self.params, self.packed = model, wind, params, packed
        rng = seeds.rng(seed, "spring-noise")
        self._noise = NoiseBank(model.n_branch, 2, params.spring_noise_beta, params.spring_noise_rate_hz, rng)
        self._noise_load = np.zeros((model.n_branch, 3))
        self._noise_buf = np.zeros((model.n_branch, 2))
        self._carried = np.zeros((model.n_branch, 3))
        self._noise_amp = params.spring_noise * self.mean_drag_load()

    def mean_drag_load(self) -> F64:
        """(n,) magnitude of the horizontal drag load each branch carries in
        the directional wind alone, at rest, N (the scale of Eq. 2's noise)."""
        w, pk = self.wind, self.packed
        st = rest_state(self.model)
        calm = kernels.Wind(tex=np.zeros_like(w.textures), shift=w.shift, texel=float(w.texel),
                            mean0=w.mean, mean1=w.mean, box=w.box_lookup, offsets=w.offsets, gust=w.gust_table,
                            atm=w.atm)
        carried = np.zeros((self.model.n_branch, 3))
        kernels.spring_frame(pk.branches, pk.planes, pk.params, calm, 0.0, np.zeros_like(carried), carried,
                             st.arrays())
        return np.linalg.norm(carried, axis=1)

    def substeps(self, dt: float) -> tuple[int, float]:
        return 1, dt

    def branch_substeps(self, dt: float) -> int:
        return self.model.n_branch

    def step(self, st: State, dt: float) -> tuple[int, float, int]:
        pk = self.packed
        t = st.time + dt
        u_old = st.u.copy()
        nz = self._noise.sample(t, out=self._noise_buf)
        self._noise_load[:, 0] = self._noise_amp * nz[:, 0]  # P_B N_x(t), horizontal
        self._noise_load[:, 2] = self._noise_amp * nz[:, 1]  # P_B N_z(t), horizontal
        with tree_threads(self.model.n_tree):
            kernels.spring_frame(pk.branches, pk.planes, pk.params, wind_frame(self.wind, t, t), t,
                                 self._noise_load, self._carried, st.arrays())  # state.load stays the external load
        ok = np.isfinite(st.u).all(axis=1)
        if not ok.all():
            fail = np.full(self.model.n_tree, np.nan)
            fail[np.unique(self.model.branch_tree[~ok])] = t
            raise failure(self.model, fail)
        st.v[:] = (st.u - u_old) / dt
        return 1, dt, self.model.n_branch
