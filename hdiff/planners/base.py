"""The lower-level trajectory diffusion shared by every method.

A method is a subclass that answers three questions, each a hook:

* :meth:`LowerPlanner.make_prior` — which corruption N(ξ, K)? (``None``: N(0, I))
* :meth:`LowerPlanner.uses_key_features` — does the denoiser see key-state features?
* :meth:`LowerPlanner.uses_task_vector` — does it see the task vector ``upper_cond``?
  (default: the single-level planners on tasks whose scene inpainting cannot impose,
  ``Task.single_level_cond``; KUKA's block layout and targets)
* :meth:`LowerPlanner.make_guide` — is the reverse mean guided by a cost (EDMP)?
* :meth:`LowerPlanner.reverse` — how is the plan drawn from the prior?  (default Alg. 3;
  ``gp_mean``, a method with ``trainable = False``, returns ξ itself)

Methods with an upper level use its calibrated K_y (``method.calibrated_ky``, see
:mod:`hdiff.pipeline.upper_report`) and draw the training perturbation dY of Alg. 2
from the same measured errors.

Everything else — backbone, normaliser, schedule, optimiser (Adam), EMA, loss (eq. 16),
Diffuser-style inpainting and the sampler (Alg. 3) — is shared, so methods differ only in
how task structure enters.  All tensors crossing the task boundary are in world units;
inside, trajectories live in [−1, 1] coordinates of a per-dimension min–max normaliser.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from hdiff.diffusion import StructuredDiffusion
from hdiff.nets import MLP, KeyEncoder, build_unet
from hdiff.planners.module import DiffusionModule
from hdiff.planners.normalizer import MinMaxNormalizer


class Denoiser(nn.Module):
    """UNet plus the optional condition encoders → the UNet's condition vector: the key
    encoder over (Y, C) (paper Sec. V-B) or an MLP over the normalised task vector."""

    def __init__(self, unet: nn.Module, key_encoder: KeyEncoder | None,
                 task_encoder: MLP | None = None):
        super().__init__()
        self.unet, self.key_encoder, self.task_encoder = unet, key_encoder, task_encoder

    def forward(self, x, i, keys: dict[str, torch.Tensor] | None = None,
                task_vec: torch.Tensor | None = None):
        parts = []
        if self.key_encoder is not None:
            parts.append(self.key_encoder(keys["values"], keys["times"], keys["mask"]))
        if self.task_encoder is not None:
            parts.append(self.task_encoder(task_vec))
        return self.unet(x, i, torch.cat(parts, -1) if parts else None)


class LowerPlanner(DiffusionModule):
    """Base LightningModule of the four planners; see the module docstring."""

    #: registry name, set by :func:`hdiff.planners.register_planner`
    name: ClassVar[str] = ""
    #: whether the method needs the upper level's key states (KeyCond, hgpmp)
    needs_upper: ClassVar[bool] = False
    #: the method whose trained network this one reuses (:mod:`hdiff.pipeline.reuse`)
    weights_of: ClassVar[str | None] = None
    #: method-config keys that act only at inference (not part of the reused network)
    inference_keys: ClassVar[tuple[str, ...]] = ()

    def __init__(self, config: dict[str, Any]):
        """``config``: plain dict with ``task``, ``method``, ``model``, ``optim`` and
        ``stats`` (normaliser bounds and calibrated values); saved as hyperparameters."""
        super().__init__(config)
        method, model = config["method"], config["model"]
        stats = config["stats"]
        #: channels of ``upper_target`` diffused with the trajectory (Task.single_level_extra)
        self.extra = len(stats["upper_min"]) if (
            self.task.single_level_extra and not self.needs_upper) else 0
        low, high = list(stats["traj_min"]), list(stats["traj_max"])
        if self.extra:
            low, high = low + list(stats["upper_min"]), high + list(stats["upper_max"])
        self.normalizer = MinMaxNormalizer(low, high)
        if self.uses_task_vector():
            self.cond_norm = MinMaxNormalizer(stats["cond_min"], stats["cond_max"], eps=1e-2)
        self.diffusion = StructuredDiffusion(model["n_steps"], model.get("schedule", "cosine"),
                                             prediction=method.get("prediction", "x0"))
        self.inpaint_enabled = bool(method.get("inpaint", True))
        self.clip = model.get("clip_denoised", 1.0)
        self.denoiser = self._build_denoiser(len(low)) if self.trainable else None
        if self.trainable:
            self._init_ema()
        self.upper = None  # attached by hdiff.planners.checkpoints.attach_upper
        self._perturb_gen = torch.Generator().manual_seed(int(config.get("seed", 0)))

    def _build_denoiser(self, d: int) -> Denoiser:
        model, stats = self.config["model"], self.config["stats"]
        enc = dict(model.get("key_encoder", {}))
        encoder = task_encoder = None
        if self.uses_key_features():
            encoder = KeyEncoder(n_keys=stats["n_keys"], key_dim=len(self.task.key_dims),
                                 horizon=self.task.horizon, with_mask=True, **enc)
        if self.uses_task_vector():
            task_encoder = MLP(len(stats["cond_min"]), int(enc.get("out_dim", 64)),
                               hidden=int(enc.get("hidden", 128)))
        cond_dim = sum(e.out_dim for e in (encoder, task_encoder) if e is not None)
        unet = build_unet(model["unet"], transition_dim=d, out_dim=self.output_channels(d),
                          cond_dim=cond_dim, zero_output=self.residual_output())
        unet.check_horizon(self.task.horizon)
        return Denoiser(unet, encoder, task_encoder)

    # ---- hooks -------------------------------------------------------------------------
    def uses_key_features(self) -> bool:
        return False

    def uses_task_vector(self) -> bool:
        return self.task.single_level_cond and not self.needs_upper

    def task_vector(self, upper_cond) -> torch.Tensor | None:
        """The normalised task vector for the denoiser, or None when it sees none."""
        if not self.uses_task_vector():
            return None
        return self.cond_norm(torch.as_tensor(upper_cond, dtype=torch.float32,
                                              device=self.device))

    def residual_output(self) -> bool:
        """Whether :meth:`output_map` adds the denoiser's output to a base (ξ); its
        output layer then starts at zero, so the untrained planner plans the base."""
        return False

    def output_channels(self, d: int) -> int:
        """Denoiser output width: d, or the prior's white-noise width under ε-prediction."""
        return d

    def make_prior(self, keys: dict[str, torch.Tensor]):
        """The corruption prior for a batch of normalised keys; ``None`` = N(0, I)."""
        return None

    def output_map(self, prior, keys):
        """``f(out)``: the denoiser's estimate (τ̂0 or ε̂) from its raw output for this
        batch's prior and keys (hgpmp: ξ + residual), or None for the output itself."""
        return None

    def make_guide(self, conditions: dict[str, torch.Tensor]):
        """``guide(mean, step)`` for the sampler, or ``None``."""
        return None

    # ---- keys and inpainting -----------------------------------------------------------
    def normalize_keys(self, times, values, var) -> dict[str, torch.Tensor]:
        """World-unit key states → normalised values, variances (× a²) and the mask."""
        a, b = self.normalizer.select(self.task.key_dims)
        a, b = a.to(values), b.to(values)
        var = torch.as_tensor(var, dtype=torch.float64)
        mask = torch.isfinite(var)
        vals = torch.where(mask.to(values.device), values * a + b, torch.zeros_like(values))
        scale = float(self.config["method"].get("ky_scale", 1.0))
        var_n = var * (a.double().cpu() ** 2) * scale
        return {"times": torch.as_tensor(times, dtype=torch.long, device=values.device),
                "values": vals, "var": var_n, "mask": mask.to(values)}

    def _with_extra(self, traj, upper, mask, values):
        """Append the ``upper_target`` channels (unconstrained by inpainting)."""
        if not self.extra:
            return traj, mask, values
        seq = upper.reshape(*upper.shape[:2], -1).to(values.dtype)
        pad = torch.zeros_like(seq)
        return (None if traj is None else torch.cat([traj, seq], -1),
                torch.cat([mask, pad.bool()], -1), torch.cat([values, pad], -1))

    def inpainter(self, mask: torch.Tensor, values_world: torch.Tensor):
        if not self.inpaint_enabled:
            return None
        target = self.normalizer(values_world)

        def inpaint(x: torch.Tensor) -> torch.Tensor:
            return torch.where(mask.to(x.device), target.to(x), x)

        return inpaint

    def calibration(self) -> dict[str, Any] | None:
        """The attached upper level's measured key errors, when ``method.calibrated_ky``
        (else None: the task config's fixed K_y and perturbation): against the windows'
        true keys (``method.ky_reference = truth``) or against the nearest demonstrated key
        set (``nearest``, :mod:`hdiff.pipeline.upper_report`), estimated by their mean
        square or, with ``method.ky_estimator = median``, by the Gaussian that fits their
        bulk (:func:`hdiff.tasks.maze2d.metrics.median_variance`)."""
        method = self.config["method"]
        if not self.needs_upper or not method.get("calibrated_ky", True):
            return None
        if self.upper is None:
            raise ValueError(f"{self.name} uses its upper level's calibrated K_y but none is "
                             "attached; train with hdiff-train or pass upper_run=<run id>.")
        cal = self.upper.calibration
        for key, value, default in (("ky_reference", "nearest", "truth"),
                                    ("ky_estimator", "median", "mean_square")):
            if method.get(key, default) != value:
                continue
            if cal is None or value not in cal:
                raise ValueError(f"method.{key}={value}, but the upper level's calibration "
                                 f"has no {value!r} entry; hdiff-train adds it to a reused "
                                 f"upper level (or set method.{key}={default}).")
            cal = cal[value]
        return cal

    def error_sets(self) -> np.ndarray:
        """``method.perturb = errors``: the attached upper level's measured waypoint error
        sets (S, n_wp, 4) against the same reference as K_y (``method.ky_reference``),
        converted once per attached upper level (it is read every training step)."""
        cached = getattr(self, "_error_sets", None)
        if cached is not None and cached[0] is self.upper:
            return cached[1]
        if self.upper is None or self.upper.calibration is None:
            raise ValueError(f"method.perturb=errors draws dY from the upper level's measured "
                             f"errors, but {self.name} has no calibrated upper level attached; "
                             "train with hdiff-train (or set method.perturb=true).")
        cal = self.upper.calibration
        if self.config["method"].get("ky_reference", "truth") == "nearest":
            cal = cal.get("nearest") or {}
        if cal.get("errors") is None:
            raise ValueError("method.perturb=errors, but the upper level's calibration keeps "
                             "no error sets; hdiff-train adds them to a reused upper level.")
        self._error_sets = (self.upper, np.asarray(cal["errors"], np.float32))
        return self._error_sets[1]

    def key_variances(self, var, cal: dict[str, Any] | None) -> torch.Tensor:
        """K_y's diagonal per key: the calibrated one ``cal["key_var"]`` (broadcast), or
        ``var`` as given when ``cal`` is None."""
        var = torch.as_tensor(var, dtype=torch.float64)
        if cal is None:
            return var
        return torch.as_tensor(cal["key_var"], dtype=torch.float64).expand_as(var).clone()

    # ---- training ----------------------------------------------------------------------
    def training_step(self, batch: dict[str, torch.Tensor], _idx: int) -> torch.Tensor:
        if self.needs_upper:
            cal = self.calibration()
            batch = {**batch, "key_var": self.key_variances(batch["key_var"], cal)}
            perturb = self.config["method"].get("perturb", True)
            if perturb == "upper":
                batch = self.task.with_upper_keys(batch, self._upper_keys(batch["upper_cond"]))
            elif perturb == "errors":
                batch = self.task.with_error_keys(batch, self._perturb_gen, self.error_sets())
            elif perturb:
                batch = self.task.perturb_keys(batch, self._perturb_gen, cal)
        traj, mask, values = self._with_extra(batch["traj"], batch["upper_target"],
                                              batch["inpaint_mask"], batch["inpaint_values"])
        x0 = self.normalizer(traj)
        keys = self.normalize_keys(batch["key_times"], batch["key_values"], batch["key_var"])
        prior = self.make_prior(keys)
        n = x0.shape[0]
        i = torch.randint(1, self.diffusion.n_steps + 1, (n,), device=x0.device)
        noise_dim = x0.shape[-1] if prior is None else prior.noise_dim
        noise = torch.randn(n, x0.shape[1], noise_dim, device=x0.device, dtype=x0.dtype)
        x_i = self.diffusion.q_sample(x0, i, prior, noise=noise)
        inpaint = self.inpainter(mask, values)
        if inpaint is not None:
            x_i = inpaint(x_i)
        out = self.denoiser(x_i, i, keys if self.uses_key_features() else None,
                            self.task_vector(batch["upper_cond"]))
        compose = self.output_map(prior, keys)
        if compose is not None:
            out = compose(out)
        if inpaint is not None and self.diffusion.prediction == "x0":
            out = inpaint(out)
        loss = self.diffusion.loss(out, x0, i, prior, noise=noise).mean()
        weight = float(self.config["method"].get("mse_weight", 0.0))
        if weight:   # optional data-space term (method.mse_weight; x0-prediction only)
            mse = (out - x0).pow(2).mean()
            self.log("train/mse", mse)
            loss = loss + weight * mse
        return self._log_loss("train/loss", loss)

    def _upper_keys(self, upper_cond: torch.Tensor) -> torch.Tensor:
        """``method.perturb = upper``: one sample of the attached upper level per training
        window, so the lower level trains on keys that err the way the upper level's do
        (waypoints on the wrong side of a wall, not only Gaussian jitter)."""
        upper = getattr(self, "upper", None)
        if upper is None:
            raise ValueError("method.perturb=upper trains on the upper level's samples, but no "
                             "upper level is attached; train through hdiff-train.")
        samples = upper.sample(upper_cond.cpu().numpy(), self._perturb_gen)
        return torch.as_tensor(samples, dtype=torch.float32, device=upper_cond.device)

    # ---- planning (Alg. 3) -------------------------------------------------------------
    @torch.no_grad()
    def plan(self, conditions: dict[str, np.ndarray], keys: dict[str, np.ndarray] | None,
             generator: torch.Generator | None = None, return_chain: bool = False,
             sample_steps: int | None = None, eta: float = 0.0,
             start_step: int | None = None) -> dict[str, torch.Tensor | None]:
        """Alg. 3 for evaluation conditions (and upper-level keys), in world units:
        ``traj`` (B, H, d), ``extra`` (B, H, e) or None, ``chain`` (N+1, B, H, d) or None,
        ``prior_mean`` (B, H, d): the GP posterior mean ξ (methods with a prior) or None.
        ``sample_steps=k``: the structured DDIM sampler with k denoiser calls and noise
        scale ``eta`` (:meth:`StructuredDiffusion.p_sample_loop`), from ``start_step`` if
        given (the truncated chain); None: the full chain."""
        dev = self.device
        mask = torch.as_tensor(conditions["inpaint_mask"], device=dev)
        values = torch.as_tensor(conditions["inpaint_values"], dtype=torch.float32, device=dev)
        n, h, d = mask.shape
        if self.extra:
            _, mask, values = self._with_extra(None, torch.zeros(n, h, self.extra, device=dev),
                                               mask, values)
        nkeys, prior = self._keys_and_prior(keys)
        x, chain = self.reverse(prior, nkeys, conditions, mask, values, generator,
                                return_chain, sample_steps, eta, start_step)
        world = self.normalizer.inverse(x)
        xi = None if prior is None else self.normalizer.inverse(
            prior.mean.to(dtype=torch.float32, device=dev).expand(n, h, -1))
        return {"traj": world[..., :d], "extra": world[..., d:] if self.extra else None,
                "chain": None if chain is None else self.normalizer.inverse(chain)[..., :d],
                "prior_mean": None if xi is None else xi[..., :d]}

    def _keys_and_prior(self, keys: dict[str, np.ndarray] | None):
        """The normalised key states and the corruption prior they give (None, None
        without keys)."""
        if keys is None:
            return None, None
        nkeys = self.normalize_keys(keys["key_times"],
                                    torch.as_tensor(keys["key_values"], dtype=torch.float32,
                                                    device=self.device),
                                    self.key_variances(keys["key_var"], self.calibration()))
        return nkeys, self.make_prior(nkeys)

    @torch.no_grad()
    def prior_mean(self, keys: dict[str, np.ndarray]) -> np.ndarray | None:
        """ξ (B, H, d) in world units for world-unit ``keys`` (eq. 8), without a denoiser
        call; None for a planner without a prior.  Selection scores key sets by it."""
        _, prior = self._keys_and_prior(keys)
        if prior is None:
            return None
        xi = prior.mean.to(dtype=torch.float32, device=self.device)
        d = self.normalizer.scale.shape[0] - self.extra
        return self.normalizer.inverse(xi)[..., :d].cpu().numpy()

    def reverse(self, prior, keys, conditions, mask, values, generator, return_chain,
                sample_steps=None, eta=0.0, start_step=None
                ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Alg. 3's reverse chain in normalised coordinates: τ^0 and the chain (or None)."""
        dev = self.device
        net = self.ema.module
        feats = keys if self.uses_key_features() else None
        task_vec = self.task_vector(conditions["upper_cond"])
        compose = self.output_map(prior, keys)

        def denoise(x, i):
            out = net(x, i, feats, task_vec)
            return out if compose is None else compose(out)

        out = self.diffusion.p_sample_loop(
            denoise, prior, n=mask.shape[0], shape=tuple(mask.shape[1:]), generator=generator,
            clip=self.clip, inpaint=self.inpainter(mask, values),
            guide=self.make_guide(conditions), return_chain=return_chain, device=dev,
            sample_steps=sample_steps, eta=eta, start_step=start_step)
        return out if return_chain else (out, None)

