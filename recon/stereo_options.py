"""Settings of the CPU dense stereo (recon/dense_cpu.py): one frozen dataclass, checked on creation."""

from __future__ import annotations

from dataclasses import dataclass

from ..common.errors import UserError

SWEEPS = ("auto", "scene", "fronto", "both")


@dataclass(frozen=True)
class StereoOptions:
    """Dense stereo settings; the defaults are the measured choices (2 cores, 320 x 240 to 640 x 480)."""

    # neighbour selection
    neighbours: int = 4  # views matched against each reference
    min_angle_deg: float = 5.0  # usable triangulation angles
    max_angle_deg: float = 35.0
    preferred_angle_deg: float = 10.0  # closer views won over wider ones on the renders
    # matching
    # px of Gaussian blur before matching.  1.0 suited 8-sample renders without a denoiser; on the
    # FAST-denoised drafts (16 walk views of the default slab, 640x480) 0.3 took the share of fused
    # points within 2 mm of the truth from 0.92 to 0.97 and of bar points from 0.48 to 0.54.
    smooth_sigma: float = 0.3
    # The windows are kept inside a bar: a thin bar (7-9 px across at the slab default) whose windows
    # reach the textured ground takes the ground's depth (with 5 px and radius 5, 42 % of its valid
    # pixels lay over 5 mm behind the bar, a quarter over 74 mm: on the ground).  Slab default,
    # 48 views, fused (completeness at 2 mm, of the bars, precision):
    # normalisation 5 px and guide radius 5: 83.6 %, 33.1 %, 0.953; 5 and 3: 81.9 %, 39.9 %, 0.944;
    # 3 and 5: 84.7 %, 35.6 %, 0.962; 3 and 3: 83.2 %, 44.8 %, 0.955; 3 and 2: 81.6 %, 48.8 %, 0.954.
    # A 1 px match window instead of 3: 78.8 %, 38.1 %, 0.909 (with 5 and 3).
    norm_window: int = 3  # px, local mean and contrast normalisation
    match_window: int = 3  # px, normalised products summed per neighbour
    keep_best: float = 0.5  # share of the neighbours whose scores are averaged
    guide_radius: int = 3  # px, edge-aware aggregation of the merged score
    guide_eps: float = 1e-3  # guided filter regulariser, guide in [0, 1]
    # the sweep
    sweep: str = "auto"  # "auto": scene planes when the points have a dominant plane, fronto otherwise
    step_px: float = 1.5  # largest motion of any neighbour pixel between adjacent planes
    max_planes: int = 256  # per family
    tall_ratio: float = 0.3  # "auto" adds fronto planes when the height range exceeds this share of the near depth
    fronto_advantage: float = 0.1  # score a fronto plane needs over the scene plane to replace it
    refine: int = 1  # rounds of per-pixel surface refinement (0: none; each round adds noise on flat ground)
    refine_step_px: float = 1.0
    # fine rounds (plane_sweep._fine_rounds): the refinement again with the aggregation cut to
    # fine_radius, kept where the inverse depth departs from plane by over fine_edge.  Kept 48-view
    # workspaces of the slab default (known poses, 640 x 480), seeds 0 and 1, against no fine rounds:
    # bar completeness 78.1 -> 81.6 % and 67.4 -> 70.4 %; inspect's diameter class right for 7 -> 15
    # of 20 bars (all D10) and 3 -> 13 of 20 (its D16 main bars 0 -> 8); ground accuracy 0.25 -> 0.26
    # and 0.28 -> 0.29 mm (0.50 and 0.56 refined everywhere); fattening 19.0 -> 19.1 and 32.4 -> 33.2 %.
    # Refined everywhere on seed 0, fine_radius 2 kept more of the flattening (8 of 20 right, against
    # 16), and 0.5 px steps did less than 1 px (13 of 20).
    fine_rounds: int = 2
    fine_radius: int = 1  # px
    fine_step_px: float = 1.0
    fine_edge: float = 0.002  # of the inverse depth; a plane's ground noise stays under it
    # validity
    min_texture: float = 1.0  # gray levels of local contrast in the (blurred) reference
    min_score: float = 0.1
    min_seen: int = 2  # neighbours that must see a pixel's point (at most the best share kept)
    min_curvature: float = 0.002  # of the score between planes: flat maxima are ambiguous
    max_incidence_deg: float = 85.0  # between the ray and the fitted normal (see drop_grazing)
    normal_window: int = 9  # px, plane fit for normals (7: 1.6 deg median error on a plane, 9: 1.3)
    # geometric filter
    min_consistent: int = 2  # neighbours whose depth must confirm a pixel
    max_relative_error: float = 0.01
    max_reprojection_px: float = 1.5

    def __post_init__(self):
        if self.sweep not in SWEEPS:
            raise UserError(f"{self.sweep!r} is not a sweep; allowed: {', '.join(SWEEPS)}", field="stereo.sweep")
        if self.neighbours < 1:
            raise UserError(f"{self.neighbours} neighbours; allowed: 1 or more", field="stereo.neighbours")
