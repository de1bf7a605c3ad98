"""The simulation loop: beams fired in time order, cast, measured, and labelled with truth."""
from __future__ import annotations

import functools

import numpy as np

from .body import SEGMENT_INDEX, SEGMENTS, build_body, build_skinned_body
from .config import FRAME_DURATION_S, SimConfig
from .joints import joint_positions
from .kinematics import SkinnedKinematics, SprintKinematics
from .raycast import BodyCaster, StaticCaster
from .scan_pattern import PACKAGE_PERIOD_NS, POINT_PERIOD_NS, POINTS_PER_PACKAGE, angles_to_directions
from .scene import StaticScene
from .sensor import reflectivity_byte

# Labels of the returns. The original returns model ("basic") uses the first four (its mixed
# returns are "stray" with the ``mixed`` flag); the "extraction" model labels mixed returns
# "mixed" and multipath / blooming returns "ghost". Only "runner" points carry truth.
LABELS = ("runner", "ground", "background", "stray", "mixed", "ghost", "other_sprinter", "coach", "walker")
RUNNER, GROUND, BACKGROUND, STRAY, MIXED, GHOST = range(6)
# The other people on the track (``crowd``), each its own label after these.
OTHER_PEOPLE = ("other_sprinter", "coach", "walker")

# Surface reflectivity of each body segment at 905 nm (skin, clothing, shoes).
_SEGMENT_REFLECTIVITY = {
    "pelvis": 0.18, "trunk": 0.22, "head": 0.30,
    "upper_arm_l": 0.40, "forearm_l": 0.40, "hand_l": 0.40,
    "upper_arm_r": 0.40, "forearm_r": 0.40, "hand_r": 0.40,
    "thigh_l": 0.38, "shank_l": 0.38, "foot_l": 0.30,
    "thigh_r": 0.38, "shank_r": 0.38, "foot_r": 0.30,
}

CHUNK_PACKAGES = 125  # about one frame of beams per batch


@functools.lru_cache(maxsize=4)
def _skinned_body(height, build, clothing):
    return build_skinned_body(height, build, clothing)   # never modified once built


def body_and_kinematics(config: SimConfig):
    """The body of the configuration's body model and what poses it: the rigid model's 15
    segments, or the skinned model's pieces (segments, then joint bands); the forward motion
    of the sprint model or of a measured sprint (``config.trace``)."""
    forward = None
    if config.trace is not None:
        from .trace import ForwardTrace

        forward = ForwardTrace.from_csv(config.trace)
    if config.body_model == "skinned":
        body = _skinned_body(float(config.height), float(config.build), bool(config.clothing))
    else:
        body = build_body(config.height)
    if config.motion is not None:
        from .mocap import MocapKinematics

        segments = MocapKinematics(body, config.sprint, config.motion, forward, config.motion_cadence)
    else:
        segments = SprintKinematics(body, config.sprint, forward)
    if config.body_model == "skinned":
        return body, SkinnedKinematics(body, config.sprint, segments=segments)
    return body, segments


class World:
    """Body, kinematics, casters and sensor of one configuration."""

    def __init__(self, config: SimConfig, scene: bool = True):
        self.config = config
        self.body, self.kin = body_and_kinematics(config)
        if not scene:                  # the body and its motion only (the truth's joints)
            return
        self.scene = StaticScene.build(config.scene)
        self.static = StaticCaster(self.scene)
        self.bodycast = BodyCaster(self.body, self.kin)
        self.sensor = config.sensor
        seg_refl = np.array([_SEGMENT_REFLECTIVITY[n] for n in SEGMENTS])
        # Anatomical segment of each piece the caster reports (the identity for the rigid body).
        self.piece_segment = getattr(self.body, "piece_segment", None)
        self.seg_refl = seg_refl if self.piece_segment is None else seg_refl[self.piece_segment]
        # Other people: (label, caster, reflectivity of each piece).
        self.others = []
        for name in config.scene.people:
            from .crowd import PERSONS, person_kinematics

            person = PERSONS[name]
            body = _skinned_body(person.height, person.build, True)
            kin = SkinnedKinematics(body, segments=person_kinematics(name, body))
            self.others.append((LABELS.index(person.label), BodyCaster(body, kin), seg_refl[body.piece_segment]))

    def sprint_time(self, t_rec):
        """Sprint time (kinematics clock) of a recording time; with ``pose_time`` set, that
        one instant whatever the recording time (a runner frozen in place)."""
        if self.config.pose_time is not None:
            return np.full(np.shape(t_rec), float(self.config.pose_time), dtype=np.float64)
        return self.config.t_start + np.asarray(t_rec)

    def cast(self, origins, dir_sets, t_sprint, body_only=()):
        """Nearest surface along each world ray at its own time, for each direction set.

        Returns per set a dict: range, label (-1 none), refl, cos, seg (-1), local; then, for
        each (origins, directions) pair in ``body_only``, the body caster's own tuple
        (range, segment, local point, |cos|) for those rays against the body alone (the
        same rows, so the same times)."""
        sets = list(dir_sets) + [d for _, d in body_only]
        orig = [origins] * len(dir_sets) + [q for q, _ in body_only]
        body = self.bodycast.cast(origins, sets, t_sprint, origins=orig if body_only else None)
        n = len(dir_sets)
        people = [(label, caster.cast(origins, list(dir_sets), t_sprint), refl) for label, caster, refl in self.others]
        return ([self._combine(origins, d, b, [(lab, hits[i], refl) for lab, hits, refl in people])
                 for i, (d, b) in enumerate(zip(dir_sets, body[:n]))] + list(body[n:]))

    def _combine(self, origins, dirs, body_hit, people=()):
        r_s, kind, refl_s, cos_s = self.static.cast(origins, dirs)
        r_b, seg, local, cos_b = body_hit
        body_first = r_b < r_s
        rng = np.where(body_first, r_b, r_s)
        label = np.where(body_first, RUNNER, np.where(kind == 1, GROUND, np.where(kind == 2, BACKGROUND, -1)))
        label = np.where(np.isfinite(rng), label, -1)
        refl = np.where(body_first, self.seg_refl[np.clip(seg, 0, None)], refl_s)
        cosi = np.where(body_first, cos_b, cos_s)
        seg = np.where(body_first, seg, -1)
        local = np.where(body_first[:, None], local, np.nan)
        for lab, (r_p, seg_p, _, cos_p), refl_p in people:    # another person in front
            front = r_p < rng
            if front.any():
                rng = np.where(front, r_p, rng)
                label = np.where(front, lab, label)
                refl = np.where(front, refl_p[np.clip(seg_p, 0, None)], refl)
                cosi = np.where(front, cos_p, cosi)
                seg = np.where(front, -1, seg)
                local = np.where(front[:, None], np.nan, local)
        return {"range": rng, "label": label, "refl": refl, "cos": cosi, "seg": seg, "local": local}


def simulate_arrays(config: SimConfig):
    """Run the simulation; returns a dict of arrays over the full beam stream and per frame."""
    cfg = config
    w = World(cfg)
    sensor = cfg.sensor
    rng = np.random.default_rng(cfg.seed)
    R = sensor.rotation
    origin = sensor.position
    frame_ns = int(round(FRAME_DURATION_S * 1e9))
    n_packages = (cfg.n_frames * frame_ns) // PACKAGE_PERIOD_NS
    n_beams = n_packages * POINTS_PER_PACKAGE
    pattern = cfg.scan_pattern
    extraction = cfg.returns_model == "extraction"
    # The extraction model's extra returns draw from their own stream, so the draws of
    # everything else are those of the basic model.
    rng_x = np.random.default_rng([cfg.seed, 0x6E7]) if extraction else None
    mirror = np.array([1.0, 1.0, -1.0])

    pts_mm = np.zeros((n_beams, 3), dtype=np.int32)
    refl_b = np.zeros(n_beams, dtype=np.uint8)
    tag_b = np.zeros(n_beams, dtype=np.uint8)
    label = np.full(n_beams, -1, dtype=np.int8)
    seg_b = np.full(n_beams, -1, dtype=np.int8)
    local_b = np.full((n_beams, 3), np.nan, dtype=np.float32)
    mixed_b = np.zeros(n_beams, dtype=bool)

    from ..progress import Progress

    bar = Progress("simulating", (n_packages + CHUNK_PACKAGES - 1) // CHUNK_PACKAGES)
    for p0 in range(0, n_packages, CHUNK_PACKAGES):
        bar.step()
        p1 = min(n_packages, p0 + CHUNK_PACKAGES)
        j = np.arange(p0 * POINTS_PER_PACKAGE, p1 * POINTS_PER_PACKAGE)
        t_rec = (j * POINT_PERIOD_NS) * 1e-9
        t_sp = w.sprint_time(t_rec)
        laser = j % pattern.n_lasers
        h, v = pattern.angles(t_rec, laser)
        m = len(j)
        d_main = angles_to_directions(h, v) @ R.T
        dh, dv = sensor.footprint_offsets(m, rng)
        d_edge = angles_to_directions(h + dh, v + dv) @ R.T
        o = np.broadcast_to(origin, (m, 3))
        if extraction:
            # Halo rays (blooming) and the beams' mirror images in the track (multipath),
            # cast in the same pass as the beams (same rows, same times).
            # Which beams may bloom or come back by multipath is drawn first; the others'
            # halo and mirror rays point away from everything (backwards, into the track),
            # so they cost no casting.
            ux = rng_x.random((m, 3))
            ah = rng_x.uniform(0.0, 2.0 * np.pi, m)
            rh = cfg.returns.bloom_deg * np.sqrt(rng_x.uniform(0.0, 1.0, m))
            d_halo = angles_to_directions(h + rh * np.cos(ah), v + rh * np.sin(ah)) @ R.T
            d_halo[ux[:, 1] >= cfg.returns.p_blooming] = -d_main[ux[:, 1] >= cfg.returns.p_blooming]
            p_mp = cfg.returns.p_multipath * cfg.scene.track_reflectivity / 0.12
            d_mirror = d_main * mirror
            d_mirror[(ux[:, 0] >= p_mp) | (d_main[:, 2] >= 0)] = (0.0, 0.0, -1.0)
            a, b, halo, mirrored = w.cast(o, [d_main, d_edge], t_sp,
                                          body_only=[(o, d_halo), (origin * mirror, d_mirror)])
        else:
            a, b = w.cast(o, [d_main, d_edge], t_sp)

        u = rng.random((m, 5))
        r_out = a["range"].copy()
        lab = a["label"].copy()
        refl = a["refl"].copy()
        cosi = a["cos"].copy()
        seg = a["seg"].copy()
        loc = a["local"].copy()
        tag = np.zeros(m, dtype=np.uint8)
        mixed = np.zeros(m, dtype=bool)

        # Footprint edge sees something while the centre misses (grazing a silhouette).
        edge_only = ~np.isfinite(a["range"]) & np.isfinite(b["range"]) & (u[:, 0] < 0.5)
        for key_src, arr in (("range", r_out), ("label", lab), ("refl", refl), ("cos", cosi), ("seg", seg)):
            arr[edge_only] = b[key_src][edge_only]
        loc[edge_only] = b["local"][edge_only]
        # Mixed returns: the footprint straddles two surfaces at nearby ranges.
        both = np.isfinite(a["range"]) & np.isfinite(b["range"])
        gap = np.where(both, np.abs(np.where(both, a["range"], 0) - np.where(both, b["range"], 0)), np.inf)
        differ = both & ((a["label"] != b["label"]) | (a["seg"] != b["seg"])) & (gap > 0.05) & (gap < sensor.mix_window)
        mix = differ & (u[:, 1] < sensor.p_mixed)
        near = np.minimum(a["range"], b["range"])
        wgt = rng.uniform(0.15, 0.85, m)
        r_out[mix] = near[mix] + wgt[mix] * gap[mix]
        refl[mix] = 0.5 * (a["refl"][mix] + b["refl"][mix])
        cosi[mix] = np.minimum(a["cos"][mix], b["cos"][mix])
        lab[mix] = MIXED if extraction else STRAY
        seg[mix] = -1
        loc[mix] = np.nan
        mixed[mix] = True
        tag[mix & (u[:, 2] < 0.4)] = 0b10          # spatial confidence: moderate
        if extraction:
            _ghost_returns(w, ux, halo, mirrored, r_out, lab, refl, cosi, seg, loc, tag)
        # Detection of what the beam hit (reflectivity, incidence, range) and drop-outs.
        ok = np.isfinite(r_out)
        pdet = np.zeros(m)
        pdet[ok] = sensor.detection_probability(r_out[ok], refl[ok], cosi[ok])
        detected = ok & (u[:, 3] < pdet * (1.0 - sensor.p_dropout))
        # Stray returns (dust, multipath) anywhere in front of the first surface.
        stray = u[:, 4] < sensor.p_stray
        limit = np.where(ok, np.minimum(r_out, 120.0), 120.0)
        r_stray = sensor.min_range + rng.random(m) * np.maximum(limit - sensor.min_range, 0.0)
        r_out = np.where(stray, r_stray, r_out)
        lab = np.where(stray, STRAY, lab)
        refl = np.where(stray, rng.uniform(0.02, 0.2, m), refl)
        cosi = np.where(stray, 1.0, cosi)
        seg = np.where(stray, -1, seg)
        loc[stray] = np.nan
        mixed &= ~stray
        tag = np.where(stray & (rng.random(m) < 0.3), 0b01, tag).astype(np.uint8)  # high-confidence noise
        detected = detected | stray
        detected &= r_out >= sensor.min_range
        # Measurement noise: range along the beam, angles of the reported direction.
        r_meas = r_out + rng.normal(0.0, sensor.range_sigma, m)
        hn = h + rng.normal(0.0, sensor.angle_sigma_deg, m)
        vn = v + rng.normal(0.0, sensor.angle_sigma_deg, m)
        d_rep = angles_to_directions(hn, vn)            # sensor frame
        p_s = d_rep * np.where(detected, r_meas, 0.0)[:, None]
        mm = np.round(p_s * 1000.0).astype(np.int64)
        mm[~detected] = 0
        sl = slice(j[0], j[-1] + 1)
        pts_mm[sl] = mm
        refl_b[sl] = np.where(detected, reflectivity_byte(refl, cosi, rng), 0)
        tag_b[sl] = np.where(detected, tag, 0)
        label[sl] = np.where(detected, lab, -1)
        seg_b[sl] = np.where(detected & (lab == RUNNER), seg, -1)
        local_b[sl] = np.where((detected & (lab == RUNNER))[:, None], loc, np.nan)
        mixed_b[sl] = detected & mixed

    # A point at exactly (0, 0, 0) mm means "no return" in Livox data.
    valid = np.any(pts_mm != 0, axis=1)
    label[~valid] = -1

    # Ground truth per frame at its reference time (middle of the frame).
    frame_of_beam = (np.arange(n_beams, dtype=np.int64) * POINT_PERIOD_NS) // frame_ns
    t_ref = (np.arange(cfg.n_frames) + 0.5) * FRAME_DURATION_S
    rot_ref, pos_ref = w.kin.pose(w.sprint_time(t_ref))
    truth = np.full((n_beams, 3), np.nan, dtype=np.float64)
    runner = label == RUNNER
    f = frame_of_beam[runner]
    s = seg_b[runner].astype(np.int64)
    truth[runner] = np.einsum("mij,mj->mi", rot_ref[f, s], local_b[runner].astype(np.float64)) + pos_ref[f, s]
    if w.piece_segment is not None:      # skinned body: report the anatomical segment of each piece
        seg_b[runner] = w.piece_segment[seg_b[runner]]

    seg_s, loc_s = w.body.surface_sample(cfg.surface_samples, seed=12345)
    surfaces = np.empty((cfg.n_frames, cfg.surface_samples, 3), dtype=np.float32)
    visible = np.zeros((cfg.n_frames, cfg.surface_samples), dtype=bool)
    head = SEGMENT_INDEX["head"]
    head_top = np.empty((cfg.n_frames, 3))
    for k in range(cfg.n_frames):
        wp = np.einsum("mij,mj->mi", rot_ref[k, seg_s], loc_s) + pos_ref[k, seg_s]
        surfaces[k] = wp
        visible[k] = w.bodycast.visible(origin, wp, seg_s, rot_ref[k], pos_ref[k])
        hv = w.body.vertices[head] @ rot_ref[k, head].T + pos_ref[k, head]
        head_top[k] = hv[np.argmax(hv[:, 2])]

    return {
        "points_mm": pts_mm, "reflectivity": refl_b, "tag": tag_b, "label": label, "segment": seg_b,
        "local": local_b, "mixed": mixed_b, "truth": truth, "frame": frame_of_beam,
        "n_packages": n_packages, "t_ref": t_ref, "surfaces": surfaces, "surface_visible": visible,
        "surface_segment": (seg_s if w.piece_segment is None else w.piece_segment[seg_s]).astype(np.int8), "pelvis": pos_ref[:, 0], "head_top": head_top,
        "velocity": np.zeros(cfg.n_frames) if cfg.frozen else w.kin.velocity(w.sprint_time(t_ref)),
        "joints": joint_positions(w.body, rot_ref, pos_ref),
        **sprint_truth(cfg, w.kin),
    }


def _ghost_returns(w, u, halo, mirrored, r_out, lab, refl, cosi, seg, loc, tag):
    """Multipath and blooming returns of the extraction model (in place, label GHOST).

    Multipath: a beam that hits the track may come back by way of the runner; the beam's
    mirror image in the track plane (sensor and direction with z negated), cast against the
    body at the beam's own time, gives that path's length, reported along the beam (below
    the track). Blooming: a halo ray at a random offset within ``bloom_deg`` of a beam that
    does not see the runner; where it meets the body well in front of what the beam sees,
    the beam may report the body's range. ``halo`` and ``mirrored`` are the body caster's
    results for the beams drawn for either (``u``: the draws)."""
    m = len(r_out)
    rm, segm, _, cosm = mirrored
    take = (lab == GROUND) & np.isfinite(rm) & (rm > r_out)
    idx = np.flatnonzero(take)
    r_out[idx] = rm[idx]
    lab[idx] = GHOST
    refl[idx] = 0.3 * w.seg_refl[segm[idx]]
    cosi[idx] = cosm[idx]
    seg[idx] = -1
    loc[idx] = np.nan
    rb, segb, _, cosb = halo
    behind = np.full(m, np.inf)
    seen = np.isfinite(r_out) & np.isfinite(rb)
    behind[seen] = r_out[seen] - rb[seen]
    take = (lab != RUNNER) & (lab != MIXED) & (lab != GHOST) & np.isfinite(rb) & (behind > 0.5)
    idx = np.flatnonzero(take)
    r_out[idx] = rb[idx]
    lab[idx] = GHOST
    refl[idx] = 0.5 * w.seg_refl[segb[idx]]
    cosi[idx] = cosb[idx]
    seg[idx] = -1
    loc[idx] = np.nan
    tag[idx] = np.where(u[idx, 2] < 0.5, 0b10, 0)


REFERENCE_STEP_S = 0.01   # sampling of the body reference's true track


def sprint_truth(cfg: SimConfig, kin: SprintKinematics | None = None) -> dict:
    """What sprint analysis is checked against, in recording seconds and track axes: the body
    reference's track and speed every 10 ms, and every foot contact that overlaps the run
    (index, foot 0 left / 1 right, touchdown, toe-off, contact point x, y, z)."""
    if kin is None:
        kin = body_and_kinematics(cfg)[1]
    n = int(round(cfg.duration / REFERENCE_STEP_S)) + 1
    t_rec = np.arange(n) * REFERENCE_STEP_S
    if cfg.frozen:
        # Standing still: one place, no speed, no foot contact begins or ends.
        t_sp = np.full(n, float(cfg.pose_time))
        return {"reference_t": t_rec, "reference_position": kin.reference_position(t_sp),
                "reference_velocity": np.zeros(n), "contacts": np.zeros((0, 7)), "onset": np.float64(0.0 - cfg.t_start)}
    t_sp = t_rec + cfg.t_start
    c = kin.contacts(cfg.t_start + cfg.duration, max(cfg.t_start - 1.0, 0.0))
    keep = c["toe_off"] >= cfg.t_start
    contacts = np.column_stack([c["index"][keep], c["foot"][keep], c["touchdown"][keep] - cfg.t_start,
                                c["toe_off"][keep] - cfg.t_start, c["position"][keep]]).astype(np.float64)
    return {"reference_t": t_rec, "reference_position": kin.reference_position(t_sp),
            "reference_velocity": kin.velocity(t_sp), "contacts": contacts.reshape(-1, 7),
            "onset": np.float64(0.0 - cfg.t_start)}
