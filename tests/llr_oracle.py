"""A plain, literal numpy implementation of Algorithms 1 and 2: the oracle for the kernels.

Written for clarity, not speed: a Python list of samples, neighbours by sorting, the local
fit by least squares on the augmented matrix. It makes the same documented decisions as
``mbi_cli.llr.LLR`` (wrapped, query-centred coordinates; relative ridge on the slopes; ties
to the older sample; extrapolation guard clamping to the neighbours' box).
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2 * np.pi


def wrap(v, periodic):
    v = np.array(v, dtype=float)
    w = (v + np.pi) % TWO_PI - np.pi
    return np.where(periodic, w, v)


class OracleLLR:
    def __init__(self, d_in, d_out, k, weights, periodic, n_max, gamma, adjust, guard,
                 ridge=1e-12, replace="relevance", rcond=1e-6):  # fmt: skip
        self.k, self.n_max, self.gamma = k, n_max, gamma
        self.adjust, self.guard, self.ridge, self.replace = adjust, guard, ridge, replace
        self.rcond = rcond
        self.w = np.asarray(weights, dtype=float)
        self.periodic = np.asarray(periodic, dtype=bool)
        self.d_in, self.d_out = d_in, d_out
        self.samples = []  # dicts: id, x, y, eps
        self.next_id = 0

    # Algorithm 1, step 1: k nearest neighbours in the weighted L1 metric (wrapped)
    def neighbours(self, q):
        q = wrap(q, self.periodic)
        dists = []
        for s in self.samples:
            a = np.abs(s["x"] - q)
            a = np.where(self.periodic, np.minimum(a, TWO_PI - a), a)
            dists.append((float(np.sum(self.w * a)), s["id"], s))
        dists.sort(key=lambda t: (t[0], t[1]))
        return [t[2] for t in dists[: self.k]]

    # Algorithm 1, step 2: solve beta^T X = Y in query-centred, scaled coordinates.
    # Least squares about the neighbours' mean (which fixes the intercept even when the
    # slopes are underdetermined: then they are the minimum-norm ones), ridge on the slopes.
    def fit(self, q, nbrs):
        q = wrap(q, self.periodic)
        Z = np.array([self.w * self._wrapdiff(s["x"], q) for s in nbrs])
        Y = np.array([s["y"] for s in nbrs])
        zbar, ybar = Z.mean(axis=0), Y.mean(axis=0)
        Zc, Yc = Z - zbar, Y - ybar
        G = Zc.T @ Zc
        lam = self.ridge * np.trace(G) / self.d_in
        # input directions in order; one whose residual variance, given the kept earlier
        # ones (the Schur complement: the squared Cholesky pivot), is below rcond times its
        # own is dependent and gets slope 0
        kept = []
        for a in range(self.d_in):
            g = G[kept, a]
            Gk = G[np.ix_(kept, kept)] + lam * np.eye(len(kept))
            pivot = G[a, a] + lam - (g @ np.linalg.solve(Gk, g) if kept else 0.0)
            if pivot > 0 and pivot > self.rcond * (G[a, a] + lam):
                kept.append(a)
        B = np.zeros((self.d_in, self.d_out))
        if kept and np.trace(G) > 0:
            Zk = Zc[:, kept]
            A = np.vstack([Zk, np.sqrt(lam) * np.eye(len(kept))])
            rhs = np.vstack([Yc, np.zeros((len(kept), self.d_out))])
            B[kept], *_ = np.linalg.lstsq(A, rhs, rcond=None)
        beta = np.vstack([ybar - zbar @ B, B])  # [intercept at the query; slopes]
        return beta, Z

    def _wrapdiff(self, x, q):
        d = x - q
        return np.where(self.periodic, (d + np.pi) % TWO_PI - np.pi, d)

    def f_at(self, beta, z):
        return beta[0] + z @ beta[1:]

    # Algorithm 1, step 3
    def predict(self, q):
        nbrs = self.neighbours(q)
        beta, Z = self.fit(q, nbrs)
        z = np.zeros(self.d_in)
        if self.guard:
            z = np.clip(z, Z.min(axis=0), Z.max(axis=0))
        return self.f_at(beta, z)

    # Algorithm 2
    def learn(self, x, y):
        x = wrap(x, self.periodic)
        y = np.asarray(y, dtype=float)
        evicted = None
        if self.samples:
            nbrs = self.neighbours(x)
            beta, Z = self.fit(x, nbrs)
            eps = float(np.sum((y - self.f_at(beta, np.zeros(self.d_in))) ** 2))
        else:
            nbrs, eps = [], 0.0
        self.samples.append({"id": self.next_id, "x": x, "y": y.copy(), "eps": eps})
        self.next_id += 1
        for i, s in enumerate(nbrs):
            fi = self.f_at(beta, Z[i])
            s["eps"] = self.gamma * s["eps"] + (1 - self.gamma) * float(np.sum((s["y"] - fi) ** 2))
            if self.adjust:
                s["y"] = fi
        if self.n_max is not None and len(self.samples) > self.n_max:
            if self.replace == "oldest":
                j = min(range(len(self.samples)), key=lambda i: self.samples[i]["id"])
            else:
                j = min(
                    range(len(self.samples)),
                    key=lambda i: (self.samples[i]["eps"], self.samples[i]["id"]),
                )
            evicted = self.samples.pop(j)["id"]
        return evicted
