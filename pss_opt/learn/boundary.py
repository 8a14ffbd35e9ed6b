"""Mode boundaries F_ij (paper 3.3, Eq. 3.8–3.12) and their curves z_ij(s) (paper 3.5).

For every observed contact onset i → j, where mode j's chain is mode i's chain plus one
group (I_C^(i) ⊂ I_C^(j)), k = T(i) is the *cause* group and ℓ = T(j) the *effect*
group. The boundary lives in x = [y^(k); y^(ℓ)] (raw observation units). B_ij (Eq. 3.8)
holds the configurations just before (B^0, mode i, label +1) and just after (B^1, mode j,
label −1) each onset; a Gaussian-kernel SVM (:func:`pss_opt.opt.fit_svm`) gives F_ij,
positive in mode i.

Decisions where the paper is silent:

- Contact breaks j → i are used too, with the labels swapped: the sample after a break
  is free (B^0); the in-contact sample (B^1) is the last one surely in contact, t − 2 for
  a break at t when the step ending at t − 1 was in contact too, else t − 1. The sample
  just before a break is not: the hand may leave the body within the last step that
  still moved it (case 1: a third of them lie 2–30 mm off the contact surface, an
  onset's in-contact sample within 0.1 mm). Breaks nearly double the data; leaving them
  out costs accuracy (case 2: 0.94 → 0.90); the t − 2 rule gains 1–2 points and moves
  the curve nodes at the box's corners from 3–4 cm to ≤ 2 cm off the surface.
  Transitions that add or drop several groups at once (hand → box → ball in one step)
  belong to no single boundary and are not used. A one-step contact is an onset and a
  break: two events.
- The kernel's coordinates (an extension of Eq. 3.9, chosen from the data). The contact
  surface moves with the touched body, so besides the paper's kernel on x itself F may
  be a Gaussian-kernel SVM on

      u = T x = [y^(k) − D y^(ℓ);  w y^(ℓ)],   w = 0.3,

  the cause's position relative to the effect plus the effect's own configuration,
  down-weighted. D (dim k × dim ℓ) is the *contact frame*: the transpose of the
  orthogonal polar factor of the least-squares gain A of Δy^(ℓ) ≈ A Δy^(k) over all
  logged steps in which O^k drives O^ℓ. A pushed body moves along the contact normal, so
  A is the frame change times a symmetric gain (the mean of the normals' outer
  products) and its polar factor is the frame change alone, whatever the mix of contact
  directions (:func:`pss_opt.learn.motion_map.contact_frame` is the same fit for the
  hand and a chain's tip; a plain regression Δy^(k) ≈ D Δy^(ℓ) is biased by the
  sliding component: 0.55 and 1.24 on the diagonal for case 2's ball). In u the
  contacts with the effect at every place lie on one surface, so all events inform each
  slice, where a kernel on x only interpolates between effect configurations that were
  seen. The y^(k) block of T is the identity, so F and ∂F/∂y^(k) keep raw units, and
  every slice at a fixed y^(ℓ) is again an isotropic Gaussian expansion on x
  (:meth:`ContactFrameSVM.slice`, which the contour solver gets).
- Rotating frames (a further extension, for a cause with a pose, dim y^(k) > dim y^(ℓ) = 2,
  e.g. an L tool's corner and angle touching a ball). A linear frame cannot express a
  contact surface that turns with the cause; in the cause's own frame it is one fixed
  shape (the tool inflated by the ball's radius). So one cause coordinate a is tried as
  a rotation angle and a pair (p, q) as the frame origin:

      u = [R(−ε y^(k)_a) (y^(ℓ) − (y^(k)_p, y^(k)_q));  w y^(k)_rest;  w y^(ℓ)],  w = 0.01,

  ε = ±1 the angle's sense (the effect's coordinates may come in either order), rest the
  cause coordinates other than p, q. Nothing names a coordinate: every (a, p, q, ε) is
  a candidate (12 for dim y^(k) = 3; the polar contact frame does not tell the pairing,
  on case 3 seed 1 it pairs ball.y with the tool's angle), σ_s the data scale of u. On
  more than 80 events the candidates are screened by the same cross-validation on 80
  events spread over the log and the best 4 go on to the full selection. A rotating frame
  replaces the paper's kernel when it classifies more of the held-out folds' samples at
  all, without the paired-standard-error margin the linear frame needs: a surface that
  turns with the cause is what a rigid cause with a pose implies, and the kernel on x
  cannot express it (case 3 seed 4's tool → ball: CV 0.967 against 0.957, inside the
  margin, so it kept the kernel on x; held out 0.61 → 0.77 with the frame; seeds 0–3
  chose the frame anyway and are unchanged). Nor does the linear frame replace the best
  rotating frame, however it scores: cross-validation on B_ij alone under-rates the
  rotating frame, since only a chosen rotating frame is fitted on the surface samples
  below, and a linear frame cannot turn with the cause. Case 3 seed 6 learned from four
  runs: CV 0.884 against the linear frame's 0.895, more than one paired standard error
  apart. Held out on the other seeds' one-run B_ij it scores 0.928 with its rotating
  frame and 0.764 with the linear one. Before, the rotating frame gave way when it was
  more than one paired standard error worse. That changed only this schema of the 30
  measured (seeds 0–19 one run, seeds 0–9 four runs); every pair of seeds 0–9 (four runs
  on one run): tool → ball 0.934 → 0.950, worst pair 0.579 → 0.804. D is then the
  translation u is invariant to (D_p0 = D_q1 = 1), which carries samples and curves
  between levels as a linear frame does; :class:`ContactFrameSVM` gives F, ∂F/∂x
  (through ∂u/∂x), its CasADi expression and its slices for either kind. Measured on
  case 3 (one run, ``pss.learn``, trained on seed s and tested on the events of the four
  other seeds, s = 0–4): tool → ball 0.58, 0.54, 0.62, 0.55, 0.47 → 0.78, 0.75, 0.86,
  0.87, 0.47 (seeds 0–3 choose the tool's angle and corner; seed 4 has 17 events and
  keeps the paper's kernel). With the present exploration (HEAD c1604c4, 180–230
  events), the same test gives 0.85, 0.78, 0.85, 0.91, 0.77 (all five choose a rotating
  frame; per test seed 0.67–0.97). That is not the cap of the samples: a classifier that
  knows the L's true shape and calls a sample in contact when the ball lies within 0.1
  mm of it gets 0.97–0.99 per seed (within 1 mm: 0.92–0.97, so the free samples within
  0.1–1 mm of contact are only 2–5 %). The kernel fitted on B_ij alone is short on
  coverage: each seed touches other faces of the L, and the held-out free samples it
  calls in contact lie 1–12 mm off the L and 2–4 cm from every free sample the training
  seed logged, while its sustained pushes lie within 1 mm of most held-out contacts.

  So a chosen rotating frame is fitted on more of what the log holds (an extension of
  Eq. 3.8; :func:`_surface_samples`, arrays only). Every sample t in mode j whose next
  step is in mode j too (the cause still pushes the effect, so at t they touch; case 3:
  1,400–2,600 per seed, 99 % on the L, all within 1.5 mm of it) is a −1 sample,
  at most one per grid cell of 0.05 × the data scale of u in the rotated block (so
  replays of one contact count once; 120–210 kept); and a pushed body moves along the
  contact normal (case 3: cos ≥ 0.95 to the true normal for 95 % of the steps), so each
  gets a free twin (+1), the effect moved 0.005 × the data scale (≈ 1 mm) further along
  its own step into t, and inner twins (−1) 0.2, 0.4, …, 1.0 × the data scale inward
  along it while no logged sample lies within 0.1 × the data scale of the way in (the
  effect never enters the cause, so a logged sample there means the way left the body).
  σ_s is 0.8 × the data scale of u and w is 0.3 × the selected w. Without the inner
  twins F is positive again deep inside the L, more than 2σ_s from every sample, where
  the bias wins, and curves ran through those islands. Measured (full schedule, seeds
  0–4, HEAD 0be391a's logs refitted; each seed's F tested on the four other seeds'
  B_ij): tool → ball per train seed 0.85, 0.78, 0.85, 0.91, 0.77 → 0.94, 0.88, 0.95,
  0.92, 0.85 (mean 0.831 → 0.905, worst pair 0.67 → 0.78); the errors left are free
  samples within 1–2 mm of the L and contacts on faces the training seed never touched
  (seed 4 never pushed with the handle's top, where a third of seed 3's after samples
  lie, 9–16 cm from its contacts). The curves' nodes lie 0.5–1.7 mm from the L at the
  median (was 0.8–10.5 mm) and within 5 mm at every level but one node (seed 4's first
  level, 3.5 cm); seed 0's second level had 27 of 51 nodes 1–5.4 cm inside the L.
  fit_boundaries takes 0.2–0.7 s longer per seed (1,000–1,600 samples with B_ij and
  350–710 inner twins, 450–690 support vectors; the working set keeps the QPs small).
  What did not help: the free samples of mode i near contacts as more +1 samples
  (within 3 cm of a contact in u: 0.831 → 0.835), adding those F misclassifies and
  refitting (0.841); without inner twins, twins 2, 5 or 10 mm out (0.921, 0.89, 0.87
  with σ_s at 0.3, 1, 1 × the data scale) or 0.5 mm (0.925), ν = 100 or 10⁴ (−1
  point), a dedupe cell of 0.1 × the data scale (−2 points), all mode-j samples rather
  than sustained ones (0.866 against 0.894). σ_s decides more than accuracy, through
  the curves' s (the reachable regions bin and fit over it,
  :mod:`pss_opt.learn.reachable`): at 0.5 × 0.929, but seed 0's ellipsoid regions
  hold 0.86 of seed 3's ball positions (HEAD 0.913, 0.8 ×: 0.912; 0.7 ×: 0.867; the
  test in tests/learn/test_learn.py asks 0.9); at 0.3 × 0.929 with islands
  and folds of F = 0 that the curves follow (14–81 nodes > 1 cm off on seeds 1–4); at
  0.3 × and 1 × (0.883) seed 2's raw region ends 0.107 from the tool-to-near target
  (HEAD 0.072, within the planner's 0.1: tool-to-near 8/10 → 7/10). A cell of 0.03 ×
  (0.879 at 1 ×) and w kept at the selected 0.01 (0.894 at 1 ×) gave no more.
  The logged samples of mode i (the effect not moving) within the data scale of u of a kept
  push are +1 samples too, one per grid cell of 0.02 × it, as for a body held to a line
  (below), but only those further than 0.02 × it from every kept push: nearer ones may graze
  the effect without moving it. Without them F = 0 ran 2–8 cm off the L where few pushes
  were logged (case 3 seed 6, four runs: the ball met the hook's outer face; seed 7, one
  run: 40 mm). Measured (the cached logs of seeds 0–9 refitted, every pair, four runs on one
  run and one run on one run): tool → ball held out 0.950 → 0.950 (worst pair 0.804 →
  0.805), one run 0.920 → 0.920 (0.700 → 0.698); the largest node per seed, four runs: seed
  6 0.083 → 0.018, the rest within 2 mm of before (all within 0.02 but seed 7, 0.025); one
  run: seed 7 0.040 → 0.0044 (all within 0.008). The ball's regions (``bench_regions.py``)
  four runs 0.974 → 0.970 (worst pair 0.752 → 0.735), one run 0.770 → 0.777 (the worst
  change: four runs, seed 1 on seed 2's positions 0.976 → 0.808; the new curves moved 44
  contacts between two s bins of one family, 64 and 65 → 20 and 114, and the smaller bin's
  ellipsoid misses the ball pushed to x ≈ 2.22, 324 positions); planning unchanged (18/20
  and 12/20). With no gap the nodes are as close, but seeds 6 and 8 lose 1.8 and 1.7 points
  held out (0.949 on the mean); a gap of 0.05 × puts seed 6's nodes 0.027 off; a radius of
  0.3 or 0.5 × instead of 1 × changes nothing.
  What did not help before (kernel on B_ij alone): w = 0.3 or 0.1
  (0.65, 0.72 mean against 0.79 with the true frame), σ_s at ½ or 2 × the data scale of u
  (again at HEAD c1604c4 with the true frame: σ_s at 1, ½, 0.3, 0.2 × the data scale give
  0.83, 0.79, 0.76, 0.74, though CV rises by 1–4 points: events replayed from one onset
  repeat across folds), training on sure contacts only (0.78 against 0.79). The chosen
  (a, p, q, ε) is the tool's true angle and corner on every seed (seed 0's (1, 2, 0, −1)
  is the true frame with its axes swapped, ε = −1 for the swap). The hand's boundaries
  (dim y^(k) = 2) have no rotating candidates, so cases 1
  and 2 are unchanged.
- The effect's own frame (a point touching a posed body, dim y^(k) = 2 < dim y^(ℓ), e.g.
  case 3's hand → L tool; never in cases 1 and 2):

      u = [R(−ε y^(ℓ)_a) (y^(k) − (y^(ℓ)_p, y^(ℓ)_q));  w y^(ℓ)],  w = 0.3,

  the cause in the body's frame, where the body's surface is one fixed shape. The after
  sample lies on the body's outline *as moved in the onset step* (the L pivots by up to
  0.05 rad), 0–3 cm inside the L at rest in raw coordinates, so the paper's kernel on x
  puts F = 0 at the rest level between the two and its curve nodes 9–29 mm (median per
  seed, max 0.021–0.10) off the L at rest inflated by the hand's radius. (a, p, q, ε) is
  not chosen by CV (on case 3 the tool barely moves between a sample pair, so every
  pairing of origin and cause coordinates classifies alike: seed 3 chose hand.y − tool.x,
  its nodes up to 0.18 off) but from the motion: the candidate in which the cause moves
  least relative to the body over the logged steps of sustained contact, mean ‖Δu_k‖²
  (the contact point stays on the body, it does not swing with a wrong angle or origin);
  it picks the true frame on seeds 0–4. This frame replaces the other kernels outright
  (``cv_accuracy`` still reports its CV): within one seed CV prefers the kernel on x,
  which also separates by the tool's pose (at rest before, pivoted after), the cue that
  leaves its curve off the L. Its σ_s is the data scale of u. The curve samples are
  carried to the level *rigidly* (:meth:`ContactFrameSVM.carry`: the inverse motion of
  the body's frame, not D), so they land on the outline at the level, and at a level u_k
  is a rigid motion of y^(k): the slice is again an isotropic Gaussian expansion on x for
  the contour solver. :meth:`ModeBoundary.curve_for` carries curves the same way (the
  exploration log does not depend on it). Measured (full schedule,
  HEAD 0be391a's schemas refit, seeds 0–4): curve nodes off the L at rest inflated by
  0.01, median 1.6–12 mm (before 9–29), max 0.009, 0.027, 0.018, 0.017, 0.012 (before
  0.021, 0.033, 0.034, 0.097, 0.100); held out as above, per train seed 0.91, 0.83, 0.90,
  0.80, 0.85, mean 0.856, per test seed 0.73–0.97 (before 0.94, 0.89, 0.88, 0.82, 0.82,
  mean 0.871, 0.80–0.98; a shape oracle 0.98–0.99); case 3's planning bench (10 seeds) is
  unchanged, tool-to-near and tool-to-far 8/10 each. Where the nodes still leave the L,
  F = 0 rounds the inner corner or crosses the 6 cm thick handle between faces the seed
  touched (σ_s = 0.14–0.29). The held-out
  misses are free samples 2–5 mm off the surface (the training seed's nearest free
  samples lie further off, up to 9 mm at its 25 % quantile) and contacts on faces the
  training seed never touched (hook end, handle end). What did not help: w = 0.01 (mean
  0.858; one node 0.15 off on seed 2), 0.5, 1 (0.863, 0.875, nodes up to 0.05 off: the
  before samples all have the tool at rest and the after samples pivoted, so a large w
  separates by the tool's pose, the old kernel's cue), CV between w = 0.3 and 1 (0.868),
  at w = 0.01: σ_s at ½ or 0.7 × the data scale (0.81, 0.85), free samples logged within
  3–10 cm of the contacts as extra +1 samples (±0.2 points at the data scale; +2 points
  at σ_s = 0.1, still 0.86), an offset of F's zero toward the contact samples (±2 points). A
  large weight on y^(ℓ) in x (u = [y^(k); w y^(ℓ)], w = 10–100: 0.94–0.97) separates by
  the tool alone and its F has no zero at the rest pose or runs 6–19 cm off the contacts.

  So this frame too is fitted on more of what the log holds (an extension of Eq. 3.8;
  :func:`_effect_surface_samples`, arrays only). The tool sticks on first contact, so
  every event is an onset and the sustained contacts all sit at the grasp point; what
  the log does tell is the approach: the cause's step relative to the body, d = u_k(t) −
  u_k(t − 1) (each sample in its own body pose), points into the body. Per onset a free
  twin (+1) 0.005 × the data scale of u (0.7–1.5 mm) back along d, the contact itself
  (−1), inner twins (−1) 0.05 and 0.1 × it forward along d while no logged sample lies
  within 0.03 × it of them (the 6 cm handle: deeper twins leave it), and the logged
  samples of mode i within 0.4 × it of a contact, one per grid cell of 0.02 × it (+1);
  every added sample takes the body's pose before the onset (at rest), so the pose no
  longer tells the labels apart (the after sample has the tool pivoted). Case 3:
  540–740 added samples per seed (80–280 inner, 80–190 logged). Measured (HEAD
  df68b7a's logs refitted, seeds 0–4, tested as above): per train seed 0.91, 0.83, 0.90,
  0.80, 0.85 → 0.92, 0.91, 0.90, 0.87, 0.88 (mean 0.856 → 0.895, worst pair 0.73 →
  0.84); nodes off the inflated L median 0.4–1.9 mm (was 1.6–12), max 0.015, 0.037,
  0.012, 0.022, 0.003 (was 0.009, 0.027, 0.018, 0.017, 0.012; with the contour SQP's
  limit raised from 100 to 400 steps, where seeds 1 and 4 had stopped and taken the
  traced polyline: median 0.7–2.9 mm, max 0.015, 0.045, 0.012, 0.022, 0.021); case 3's
  planning bench unchanged (10 seeds: tool-to-near and tool-to-far 8/10, the same seeds
  fail). Seed 1's worst node is still the hook's inner corner, where F < 0 fills the
  crook 5 mm off both faces (37 free samples logged there in all). The held-out misses
  left are free samples
  2–7 mm off faces the training seed never touched (hook end, handle end, the top), 2–12
  cm (quartiles) from every free sample or contact it logged, and contacts there: the
  log has nothing to say about them. What did not help: the twins at the pivoted pose of
  the after sample (0.855) or without the contact at rest (0.885); no inner twins
  (0.893); σ_s at 0.5 or 0.7 × the data scale (0.904, 0.903, but folds of F = 0 put
  nodes 8–14 cm off on seeds 1–2), 1.2 or 1.4 × (0.899, 0.901); w × 0.5 or 2 (0.894,
  0.896), w × 0.03 or 0.1 with the free twins alone (0.868, 0.832); a free twin 0.02 or
  0.002 × the data scale out (0.895, 0.902 without the logged samples, against 0.898;
  nodes up to 0.05 off); the logged samples cost 0.3 points but put seed 4's nodes
  within 3 mm (0.029 without); all logged free samples, not only those near a
  contact (0.893, a node 0.11 off on seed 2), or points along every free step of the
  hand as more +1 samples (0.894). On four runs (the problem files' schedule; seeds 0–9,
  each on the nine others' one-run B_ij, 0.954, worst pair 0.868): σ_s chosen by CV
  between 1 and ½ × the data scale (½ wins on every seed) 0.958, worst pair 0.903 (seed
  1 on seeds 0, 2–4 0.928 → 0.945), but F = 0 bulges between the samples and the curve
  nodes lie up to 0.066, 0.131, 0.086 off on seeds 4–6 (within 0.042 at 1 ×); between 1
  and 0.7 ×, 0.959 and nodes 0.024–0.051 off on seeds 4–6. The logged free samples within
  1 × rather than 0.4 × the data scale of a contact (2.5 × as many) leave F as it is, to
  4 digits: none comes within the margin; where nodes lie off (seeds 5, 6: 0.033, 0.042,
  over the handle's top) the hand was never logged within 2–8 cm.
- Model selection by ``folds``-fold cross-validation on B_ij itself, folds by event index
  (event e in fold e mod ``folds``; both samples of an event in one fold). Candidates:
  the paper's kernel on x with σ_s = sqrt(tr Cov(B_ij)) (the data scale, the RMS
  distance of the samples from their centroid: scikit-learn's ``gamma="scale"`` idea),
  which is the default, and the contact frame with σ_s = the data scale of u. The
  default is kept unless the other classifies more of the held-out folds' samples by
  more than one paired standard error, sqrt(#samples the two classify differently) /
  #samples: on few events CV is noise (boundaries of fewer than 15 events are not
  selected on; a point touching a posed body uses the effect's frame, see above; a body
  with as many coordinates as its cause, at most 2, or held to a line, its contact frame
  on any number of events, see below). Measured with
  20,000 babbling steps, trained on one seed and tested on the onsets of three others
  (with the t − 2 rule): case 1 hand → box 0.91 → 0.93–0.95 (it is now fitted as a body
  held to a line, below), case 2 hand → ball
  0.94 → 0.95–0.96 (test seed 1: 0.97 and 0.96). What did not help: a smaller σ_s on x
  (0.1–0.3 on case 1: 0.88–0.91 against 0.91 at the data scale 0.34), ν from 10 to 10⁵
  (< 1 point), on x a CV-chosen offset of F's zero level or all sustained-contact
  samples as B^1 (±1 point); σ_s at ½ or 0.7 of the data scale of u wins CV by a point,
  but its F crosses zero again inside the box and the traced curves leave F = 0 by
  1.5–5 cm between nodes. The misclassified
  samples left are free ones within 1–5 mm of the surface (on case 1 10 % of the free
  samples lie within 1.4–6 mm of it, depending on the seed).
  An explicit ``sigma`` gives the paper's kernel on x with that width, no selection;
  ``folds=0`` gives the paper's kernel at the data scale.
- A body that moves wherever its cause pushes it (dim y^(k) = dim y^(ℓ) ≤ 2, positions
  without a pose, with a contact frame D: case 2's hand → ball in the plane, case 1's box
  → ball on a line) is fitted
  like a posed cause (above): the contact frame's candidate alone goes through the
  cross-validation, on any number of events (``cv_accuracy`` reports it; the paper's
  kernel is not a candidate), and F is trained on B_ij plus the sustained pushes, their
  free twins and inner twins (:func:`_surface_samples`; σ_s 0.8 × and w 0.3 × as there).
  Such a body moves along the contact normal, which is what the twins assume. The
  selection bullet's figures came from 20,000 babbling steps; on the problem files'
  schedules (``pss.learn``: 3,400–4,000 steps) the selected models gave case 2 0.809 held
  out (the pushes' breaks and re-contacts lie within 1–3 mm of the ball) and case 1's box
  → ball 0.966: 5–11 events, the paper's kernel on x (too few for the selection)
  separating by the ball's position, seed 0's F < 0 from 4 cm behind the ball on.
  Measured (``benchmarks/bench_boundaries.py``, full schedule, seeds 0–4, each seed's F
  on the four other seeds):

  * case 2 hand → ball: B_ij 0.809 → 0.938 (worst pair 0.721 → 0.874), its onsets alone
    (Eq. 3.8) 0.838 → 0.953 (0.755 → 0.926); curve nodes off the contact circle, max
    per seed 0.0064, 0.0046, 0.0189, 0.0107, 0.0042 → 0.0006, 0.0015, 0.0021, 0.0011,
    0.0009. Seed 4's CV had kept the paper's kernel (0.765 held out, 0.928 now). The
    onsets still misclassified are before samples within 1 mm of the ball (re-contacts
    in a push) and after samples 1–10 mm off it (one-step contacts). What did not help:
    w × 0.1 or 0.5, σ_s × 0.5–0.7 (0.909–0.931 on B_ij); keeping the CV's choice.
  * case 1 box → ball: 0.966 (worst pair 0.786) → 1.000 on every pair; nodes within
    0.1 mm (were 0.7–2 mm). Every onset has the ball at its start (1.6), so the data
    scale of u is ~1 cm and σ_s 8–11 mm: F < 0 only for overlaps of 0–19 mm (seed 0) to
    0–31 mm (seed 1), and beyond the ball positions the pushes reached (2.02–2.04) F has
    no zero (as the paper's kernel on x, which interpolates between seen ball positions
    only). Both lie outside what pushing the box produces (the task's target 1.9 is inside).
  * planning (seeds 0–9): cases 1 and 2, all five tasks 10/10 before and after.

  A body held to a line and pushed by a point in the plane (dim y^(ℓ) = 1, dim y^(k) = 2:
  case 1's hand → box; the rule reads dimensions only) is fitted the same way, with two
  more sets of samples. It moves along its line, the contact normal of the faces that move
  it (the box's sides), so the twins hold there; its faces across the line never move it
  (pressing the box's top moves nothing), so no event or push tells where they are.
  F = 0 over them is held from outside by the logged samples of mode i within
  ``_SURFACE_NEAR`` (1) × the data scale of u of a kept push, one per grid cell of 0.02 ×
  it (+1), and from inside by the hand's *blocked steps* (:func:`_blocked_steps`: the
  joints moved less than half the commanded Δθ, the arm stopped against something; not
  at a joint limit): twins where the hand was sent, y^(k)_{t−1} + λ J Δθ for λ = 0.75 and
  1 (the learned kinematics, ``fit_boundaries(kinematics=)``), −1, each kept only between
  the faces that move the body, the pushes' and inner twins' extent along the line D, and
  within 0.1 × the data scale of their extent across it (:func:`_between_faces`; the floor
  stops the hand too, beside the box, outside that extent). The world stops the arm a
  sub-step short of what blocks it: of the blocked steps within 6 cm of the box, a quarter
  stop 2–31 mm short of it (seeds 0, 2, 6), so twins at a fixed depth past the stop (0.05
  and 0.1 × the data scale, the rule before) lay outside the top's corners on some seeds
  and the planner's push-box could not turn them (seed 6, with the twins at fixed depths
  kept between the faces: its hand circled the top's right corner for 600 steps).
  Measured (``bench_boundaries.py``, seeds 0–4; nodes and planning seeds 0–9): held out
  0.879 → 0.940 (worst pair 0.826 → 0.904), onsets alone 0.877 → 0.949 (0.833 → 0.889);
  curve nodes on the side faces within 4.3 mm on every seed (were up to 44 mm), and all
  nodes, max per seed, 0.051, 0.016, 0.034, 0.008, 0.032, 0.024, 0.148, 0.046, 0.037,
  0.026 → 0.008, 0.009, 0.086, 0.003, 0.011, 0.004, 0.013, 0.021, 0.028, 0.006: the rest
  lie over the top where a seed has no sample (seed 2: 7 free samples above the top's
  right half, 8–11 cm above it, and no blocked step there; seeds 7, 8: 2–3 cm low over
  the top's middle). With four times the babbling (``bench_boundaries.py 10 case1 2
  4,1,1 1``, one run, seeds 0–9): held out 0.965 (worst pair 0.940), onsets 0.967
  (0.939), every node within 0.018 (the twins kept near a push instead: 0.960, 0.962 and
  nodes up to 0.087). Planning (seeds 0–9): reach, push-box and push-ball-with-box
  10/10, push-box 65.9 steps (75.1 before the blocked steps), with the planner's slide
  along F's level set where the route turns a corner closer than the kept margin
  (``pss_opt.plan.planner``, ``_Run._along_route``; without it seed 2's push-box stalls).
  The misses left: after samples 2–7 mm off the box (it slid on after the push; a
  classifier that knows the box and calls contact within 0.1 mm gets 0.98–1.00 per
  seed), contacts on the right face (2–7 onsets per seed; seed 3 has none below 0.22 m
  and no sample beside that part of the face) and free samples 1–3 mm off the left face.
  Measured variants: the pushes and twins alone, held out 0.932 and onsets 0.946, but
  nodes over the top up to 0.072 (seeds 0–4) and 0.20 (seeds 5–9), and push-box 9/10
  even with the slide (seed 5); free samples within 0.3 × and no blocked steps, 0.935 and
  0.946, nodes up to 0.143 (seed 8); twins at fixed depths kept within 0.1 × of a push or
  inner twin (the rule before): 0.936 and 0.943, nodes up to 0.076 but 4 of 10 seeds
  over 0.02; within 0.2 ×, nodes within 0.02 on 8 of 10 seeds but seed 0's push-box took
  557 of 600 steps; the blocked rows themselves as contacts (−1) with free twins: no
  change; σ_s 0.5, 0.65, 1 × the data scale (onsets 0.944, 0.950, 0.943; nodes over the
  top up to 0.19); D snapped to the nearest axis (0.949, worst pair 0.854; the polar frame
  is tilted 2–9° from the line by the arm's arc).
- Levels y_(b)^(ℓ) (Eq. 3.32): the events' y^(ℓ) are clustered greedily into balls of
  diameter ``level_width`` (default a quarter of the data scale sqrt(tr Cov(B_ij)),
  whatever σ_s is); every cluster of at least
  ``min_level_events`` events gives one level, the median y^(ℓ) of its events. An object
  that always starts at one place gives one level; one that starts anywhere in a range
  gives several, about ``level_width`` apart.
- Curves (section 3.5), one per level, traced through the level's in-contact samples
  only: a curve never runs where no contact was observed except between two observed
  contacts. The samples used are the *sure* ones, of contacts that lasted more than one
  step (the hand touched the body at that sample, not only somewhere within the step:
  on case 1 all 4 of 219 B^1 samples more than 2 mm off the box are one-step contacts,
  up to 14 mm, and the curve's ends sat on them; with fewer than 3 sure samples at a
  level all of them are used). They are carried to the level along the contact frame,
  y^(k) + D (y_(b)^(ℓ) − y^(ℓ)) (Newton steps from the raw sample at a box 8 cm away
  slid up the box's corner and ended curves 7 cm off it, 11 cm past the data), then
  projected onto the slice F([y^(k); y_(b)]) = 0 by Newton steps along ∇F.

  * dim y^(k) = 2: F = 0 is traced on a grid around the samples padded by the data
    scale (:func:`_zero_contour`); the line nearest to most samples is kept and cut to
    the arc the samples span. On a
    closed line the cut is the widest gap between samples, unless a gap runs further
    than a quarter of the data scale from every place the cause was ever logged at
    (carried to the level like the samples): then the gap running furthest from them.
    The hand never reaches below the floor, and on case 1 the gaps over the box's top
    and under it can be equally long (seed 2: 0.671 both; the curve went under the box,
    9 cm inside the floor). L nodes are spaced evenly along the arc by arc length and
    :func:`pss_opt.opt.fit_contour` moves the interior nodes onto F = 0 (the
    initialisation decides the local minimum: it follows the data, never a straight line
    across flat regions of F); a fitted curve that leaves the traced line by more than
    a quarter of the data scale is replaced by the traced polyline (a safeguard: on
    cases 1 and 2, seeds 0–4, the nodes stay within 0.1 mm of it). One that cuts across
    the traced line, some point of it further than that from the curve, is fitted again
    with (L − 1) m + 1 nodes, m = 2, then 4, and replaced by the traced polyline if it
    still does (:func:`_contour`). With its ends fixed, the contour's internal energy
    (Eq. 3.28) favours a short curve, and where the line turns more often than L nodes
    can follow, the interior nodes slid to one place on F = 0: on case 3's four runs the
    traced line runs all around the L (1.4–2.0 m, round its corners and the handle's end),
    and every seed's 9-node curve folded onto the hook's corner, 12–57 cm of the line
    (the handle's faces, which most contacts touch) far from it: of the contacts at its
    level (carried to it) a twentieth lay 12–45 cm or further from it. With 17 nodes each
    follows its line, that twentieth within 8 mm and every contact within 1.9 cm on 7 of
    10 seeds (seeds 6, 9: 2.8 and 3.2 cm), but for seed 4, whose F = 0 splits into two
    lines where the hook meets the handle: its curve follows the handle's, the one nearest
    to most contacts, and the hook's contacts lie 26–29 cm off. Measured (the cached logs
    of case 3's seeds 0–9 refitted): the hand → L nodes off the L (now spread over all
    its faces), largest per seed, four runs
    0.018, 0.019, 0.032, 0.014, 0.012, 0.032, 0.014, 0.012, 0.006, 0.013 → 0.009, 0.009,
    0.011, 0.012, 0.015, 0.033, 0.042, 0.012, 0.007, 0.012 (seeds 5 and 6: F = 0 bulges
    3–4 cm over the handle's top where few samples lie); one run (6 of 10 seeds now with
    17 or 33 nodes) 0.044, 0.015, 0.015, 0.013, 0.024, 0.003, 0.015, 0.029, 0.027, 0.007
    → 0.044, 0.017, 0.015, 0.013, 0.026, 0.008, 0.021, 0.034, 0.027, 0.019; the ball's
    regions (every pair of seeds) four runs 0.970 → 0.981 (worst pair 0.735 → 0.706), one
    run 0.777 → 0.760 (seeds 4, 6, 9 lose 5–7 points: their grasp bins now follow the L,
    fewer contacts each), the L's 0.999 and 0.989 (worst 0.914 → 0.956); planning
    unchanged (four runs 18/20, one run 12/20). Cases 1 and 2 (cut ≤ 0.12 × the data
    scale) are unchanged but for case 1 seed 2's one-run level over the box's top
    (0.27 ×; its nodes 0.087 → 0.098 off where F = 0 runs above the top). The end nodes are the
    extreme observed samples, which is where section 3.5's extension takes them;
    fit_contour's ``data=`` rule is not used because on boundaries observed all around
    (case 2's ball) the sample furthest along an end tangent lies on the far side of the
    loop.
  * dim y^(k) = 1: the boundary slice is a point (the median of the projected samples);
    its curve has one node and s = 0.
  * dim y^(k) ≥ 3 (the paper gives no curve; e.g. an L tool's pose touching a ball): a
    :class:`PolylineCurve` through the projected samples ordered along their first
    principal axis (moving-averaged, L nodes by arc length, projected again): s indexes
    the observed contacts along their main direction of spread. Chords between projected
    nodes cut through F's curvature or jump between pieces of F = 0 (case 3 full
    schedule, seeds 0–4: 0.63–0.89 of the worst curve within 0.01 of F = 0, |F|/‖∇F‖,
    up to 0.45 off), so while a chord's quarter points lie further than 0.005 x the data
    scale from F = 0 the chain is respaced into (L − 1) m + 1 nodes, m = 2, 4, …, 16
    (node k m is the old node k), and chords still off F = 0 are walked along it
    (tangent steps of ≤ 0.02 x the data scale, each projected back; a chord between two
    pieces of F = 0 that no walk joins is kept). Then ≥ 0.98 of every curve is within
    0.01 (the rest: one chord between pieces of F = 0 on seeds 0, 2, 3; with the rotating
    frame's surface samples below ≥ 0.97, seed 4's first level 0.945), fit_boundaries
    takes 0.06–0.18 s longer, and the planner's case 3 runs are unchanged (seeds 0–4). The nodes
    lie where F = 0 does: with F fitted on B_ij alone, on seeds 1–4 within 0.027 of the L
    touching the ball (median 2–4 mm), on seed 0 up to 0.054 inside it at one level; with
    the rotating frame's surface samples (above) 0.5–1.7 mm at the median, within 5 mm
    but one node (0.035).
    A chain node whose Newton projection moves further than 0.1 x the data scale is
    dropped (it ran onto another piece of F = 0; the chain is moving-averaged from samples
    on F = 0, so it starts near it): before, only a move over the data scale was, and
    case 3 seed 4 (four runs) had one node 82 mm off the L touching the ball, between two
    nodes 0.19 rad apart in the L's angle. Measured (the cached logs of seeds 0–9 refitted;
    largest node distance per seed): four runs 0.0815 → 0.0065 on seed 4, 0.0081 →
    0.0032 on seed 3, seed 6's 0.0855 → 0.0830 (there F = 0 itself lies 2–8 cm off the L,
    where the ball met the hook's outer face, and the raw contacts lie on it), the rest
    within 1 mm of before; one run 0.0110, 0.0083, 0.0077, 0.0087, 0.0056 → 0.0087,
    0.0023, 0.0062, 0.0079, 0.0028 on seeds 0, 1, 2, 5, 6, the rest unchanged (seed 6's
    F = 0 was then moved onto the L by the logged free samples of the rotating frame's
    surface samples, above: 0.018). Planning
    (``bench_reproduce.py``, both tasks, seeds 0–9) unchanged: four runs 18/20, one run
    12/20; the ball's regions held out (``bench_regions.py``) four runs 0.974 (worst pair
    0.748 → 0.752), one run 0.779 → 0.770 (seeds 1 and 6 lose 7–8 points, 0 and 5 gain
    2–6). A reach of 0.03 x: nodes about as close (seed 6 0.078), more of them dropped.

  Curves start at the end whose coordinates have the smaller sum, a rule that does not
  depend on the order of the observation variables. Under a contact frame a level's
  curve is carried to any other y^(ℓ) by moving its nodes by D (y^(ℓ) − y_(b)^(ℓ))
  (:meth:`ModeBoundary.curve_for`, used by ``point`` and ``parameter``): a boundary
  point wherever the body now is, not only at the levels.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from ..errors import InvalidInputError, SolverError
from ..opt import BoundaryCurve, KernelSVM, fit_contour, fit_svm
from ..opt._base import as_finite_array
from .log import ExplorationLog
from .modes import ModeStructure
from .motion_map import MotionMap, polar_gain

__all__ = ["BoundaryWarning", "ContactFrameSVM", "ModeBoundary", "PolylineCurve",
           "fit_boundaries"]

_PROJECT_ITER = 40  # Newton steps onto F = 0; converges in < 10 from the contact samples
_GRID = 120  # grid points per axis for tracing F = 0 (the contour solver refines the nodes)
# Model candidates (contact frame?, w, σ_s / data scale of u), the paper's default first.
_CANDIDATES = ((False, 1.0, 1.0), (True, 0.3, 1.0))
# Rotating-frame candidates (w, σ_s / data scale of u), tried for every (a, p, q, ε)
_ROTATING = ((0.01, 1.0),)
# The effect's own rotating frame for a point touching a posed body (w, σ_s / data scale of u)
_EFFECT = ((0.3, 1.0),)
_SCREEN_EVENTS, _SCREEN_KEEP = 80, 4  # rotating frames: screened on 80 events, best 4 kept
_SELECT_EVENTS = 500  # the selection's CV runs on at most this many events, spread over the log
# A chosen rotating frame is fitted on B_ij plus the sustained contacts (one per grid cell of
# this x the data scale of u), each with a free twin this x the data scale outward along the
# effect's step, with σ_s this x the data scale of u (see the module notes) ...
_SURFACE_CELL, _SURFACE_OFFSET, _SURFACE_SIGMA = 0.05, 0.005, 0.8
# ... and inner twins these x the data scale inward, while no logged sample lies within this x
# the data scale of the way in; w is this x the selected w
_SURFACE_DEPTH, _SURFACE_TUBE, _SURFACE_WEIGHT = (0.2, 0.4, 0.6, 0.8, 1.0), 0.1, 0.3
# ... and for a body held to a line, the logged free samples within this x the data scale of a
# push, one per grid cell of this x it, and inner twins at these fractions of the hand's
# commanded motion at its blocked steps while no logged sample lies within this x it of them
_SURFACE_NEAR, _SURFACE_FREE_CELL = 1.0, 0.02
# ... and so for a posed cause too, but further than this x the data scale from every push
_SURFACE_FREE_GAP = 0.02
_BLOCKED_REACH, _BLOCKED_TUBE = (0.75, 1.0), 0.03
# ... each kept between the faces that move the body (the pushes' and inner twins' extent
# along its line) and within this x it of their extent across the line
_BLOCKED_ACROSS = 0.1
# The effect's own frame is fitted on B_ij plus, per onset, a free twin this x the data scale of
# u back along the cause's relative step and inner twins these x it forward while no logged
# sample lies within this x it of the way in, and the logged free samples within this x it of
# an onset's contact, one per grid cell of this x it (see the module notes)
_EFFECT_OFFSET, _EFFECT_DEPTH, _EFFECT_TUBE = 0.005, (0.05, 0.1), 0.03
_EFFECT_NEAR, _EFFECT_CELL = 0.4, 0.02
_CV_MIN_EVENTS = 15  # fewer events: no selection, the paper's default model
_MIN_SURE = 3  # sure contact samples a level needs to trace its curve through them alone
_MAX_OFF = 0.25  # contour nodes may leave the traced F = 0 line by this x the data scale
_CONTOUR_SUBDIVIDE = (1, 2, 4)  # ... and the contour may cut across it by as much, else nodes x m
# dim y^(k) ≥ 3 curves: chords within this x the data scale of F = 0, else nodes x 2, 4, …
_CHORD_TOL, _SUBDIVIDE = 0.005, (1, 2, 4, 8, 16)
_WALK_STEP = 0.02  # ... and chords that still leave it walked along F = 0, steps ≤ this x scale
_NODE_REACH = 0.1  # ... and nodes that F = 0 lies further than this x scale from dropped


class BoundaryWarning(UserWarning):
    """A boundary or one of its levels was skipped (too few observed events)."""


# --------------------------------------------------------------------------- curves


@dataclass(frozen=True, eq=False)
class PolylineCurve:
    """A piecewise-linear curve z(s), s ∈ [0, L-1], through L nodes in any dimension.

    The boundary curve for a cause group that is not 2-D: one node (dim 1, the boundary
    slice is a point) or a chain through the observed contacts (dim ≥ 3). Same interface
    as :class:`pss_opt.opt.BoundaryCurve`.

    Attributes
    ----------
    nodes : ndarray (L, d)
    fixed : ndarray (dim ℓ,), the level y_(b)^(ℓ) the boundary was sliced at.
    """

    nodes: np.ndarray
    fixed: np.ndarray

    def __post_init__(self):
        for name in ("nodes", "fixed"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def s_max(self) -> float:
        return float(len(self.nodes) - 1)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.nodes, axis=0), axis=1).sum())

    def _locate(self, s) -> tuple[np.ndarray, np.ndarray]:
        s = as_finite_array(s, "s")
        if np.any((s < 0.0) | (s > self.s_max)):
            raise InvalidInputError(f"s must lie in [0, {self.s_max:g}], got values in "
                                    f"[{s.min():g}, {s.max():g}]")
        c = np.minimum(np.floor(s).astype(int), max(len(self.nodes) - 2, 0))
        return c, s - c

    def z(self, s) -> np.ndarray:
        """Curve points, shape ``s.shape + (d,)``."""
        c, p = self._locate(s)
        if len(self.nodes) == 1:
            return np.broadcast_to(self.nodes[0], np.shape(s) + self.nodes.shape[1:]).copy()
        return self.nodes[c] + (self.nodes[c + 1] - self.nodes[c]) * p[..., None]

    def dz(self, s) -> np.ndarray:
        """Tangents ∂z/∂s (zero for a one-node curve), shape ``s.shape + (d,)``."""
        c, _ = self._locate(s)
        if len(self.nodes) == 1:
            return np.zeros(np.shape(s) + self.nodes.shape[1:])
        return self.nodes[c + 1] - self.nodes[c]

    def nearest_parameter(self, points) -> np.ndarray | float:
        """Parameter s of the curve point nearest to each of ``points`` (n, d) or (d,)."""
        pts = as_finite_array(points, "points")
        single = pts.ndim == 1
        pts = np.atleast_2d(pts)
        d = self.nodes.shape[1]
        if pts.ndim != 2 or pts.shape[1] != d:
            raise InvalidInputError(f"points must have shape (n, {d}) or ({d},), got "
                                    f"{np.shape(points)}")
        if len(self.nodes) == 1:
            s = np.zeros(len(pts))
        else:
            a, seg = self.nodes[:-1], np.diff(self.nodes, axis=0)  # (L-1, d)
            rel = pts[:, None, :] - a[None]  # (n, L-1, d)
            t = np.clip((rel * seg).sum(-1) / np.maximum((seg * seg).sum(-1), 1e-300), 0, 1)
            dist = ((rel - t[..., None] * seg) ** 2).sum(-1)
            c = np.argmin(dist, axis=1)
            s = c + t[np.arange(len(pts)), c]
        return float(s[0]) if single else s


Curve = BoundaryCurve | PolylineCurve


# --------------------------------------------------------------------------- the SVM


def _frame_indices(value, name: str, into: str, dim: int, fits: bool, needs: str
                   ) -> tuple[int, int, int, int]:
    """(a, p, q, ε) as ints: three distinct integer indices into ``into`` (of dimension
    ``dim``) and ε = ±1, on boundaries where ``fits`` (else :class:`InvalidInputError`
    saying ``needs``)."""
    flat = list(np.ravel(np.asarray(value, dtype=object)))
    integers = all(isinstance(r, int | np.integer) and not isinstance(r, bool) for r in flat)
    rot = tuple(int(r) for r in flat) if integers else ()
    if not (fits and len(rot) == 4 and len(set(rot[:3])) == 3
            and all(0 <= r < dim for r in rot[:3]) and rot[3] in (1, -1)):
        raise InvalidInputError(f"{name} must be (a, p, q, sense): 3 distinct integer indices "
                                f"into {into} (dim {dim}) and sense +1 or -1, with {needs}; "
                                f"got {value!r}")
    return rot


@dataclass(frozen=True, eq=False)
class ContactFrameSVM:
    """F_ij(x) = F_u(u(x)): a Gaussian-kernel SVM (Eq. 3.9–3.12) on u(x).

    Without a rotating frame, u = T x with ``T = [[I, −D], [0, w I]]``: u = [y^(k) − D y^(ℓ);
    w y^(ℓ)] (see the module notes); D = 0, w = 1 is the paper's kernel on x itself. With
    ``rotation = (a, p, q, ε)`` (dim ℓ = 2), u is the effect in the cause's own frame,
    u = [R(−ε y^(k)_a) (y^(ℓ) − (y^(k)_p, y^(k)_q)); w y^(k)_rest; w y^(ℓ)] (rest: the
    cause coordinates other than p, q, in order; ε = ±1 the sense of the angle), and D is
    the translation u is invariant to (D_p0 = D_q1 = 1, else 0). With ``effect_rotation =
    (a, p, q, ε)`` (dim k = 2, a point touching a posed body), u is the cause in the
    effect's own frame, u = [R(−ε y^(ℓ)_a) (y^(k) − (y^(ℓ)_p, y^(ℓ)_q)); w y^(ℓ)].

    Attributes
    ----------
    svm : KernelSVM
        F_u, fitted on u of B_ij's samples (and, under a rotating frame, of the surface
        samples of the module notes); its σ_s and ν are those of the boundary.
    shift : ndarray (dim k, dim ℓ)
        D, the contact frame (zeros: the paper's kernel).
    weight : float
        w, the weight of y^(ℓ) in u.
    cv_accuracy : float
        Cross-validated share of B_ij's samples classified correctly by the chosen model
        (NaN when no selection was made).
    rotation : tuple (a, p, q, ε) of int, optional
        A rotating frame: indices into y^(k) of the angle and of the frame origin, and
        the angle's sense ε = ±1.
    effect_rotation : tuple (a, p, q, ε) of int, optional
        The effect's own rotating frame (dim k = 2 < dim ℓ, a point touching a posed body):
        u = [R(−ε y^(ℓ)_a) (y^(k) − (y^(ℓ)_p, y^(ℓ)_q)); w y^(ℓ)], indices into y^(ℓ); D is
        then D_0p = D_1q = 1 (curves are carried rigidly: :meth:`carry`).
    """

    svm: KernelSVM = field(repr=False)
    shift: np.ndarray = field(repr=False)
    weight: float = 1.0
    cv_accuracy: float = float("nan")
    rotation: tuple[int, int, int, int] | None = None
    effect_rotation: tuple[int, int, int, int] | None = None

    def __post_init__(self):
        shift = np.array(self.shift, dtype=float)
        if shift.ndim != 2 or shift.shape[0] + shift.shape[1] != self.svm.n_features_in_:
            raise InvalidInputError(f"shift must have shape (dim k, dim l) with dim k + dim l = "
                                    f"{self.svm.n_features_in_}, got {shift.shape}")
        if not (np.isfinite(self.weight) and self.weight > 0):
            raise InvalidInputError(f"weight must be positive, got {self.weight!r}")
        if self.rotation is not None:
            dk, dl = shift.shape
            rot = _frame_indices(self.rotation, "rotation", "y^(k)", dk,
                                 dl == 2, f"dim l = 2 (got {dl})")
            if not np.array_equal(shift, _translation(dk, rot)):
                raise InvalidInputError("under a rotation the shift must be the translation "
                                        f"D[p, 0] = D[q, 1] = 1 for (a, p, q, sense) = {rot}")
            object.__setattr__(self, "rotation", rot)
        if self.effect_rotation is not None:
            dk, dl = shift.shape
            rot = _frame_indices(self.effect_rotation, "effect_rotation", "y^(l)", dl,
                                 dk == 2 and self.rotation is None,
                                 f"dim k = 2 (got {dk}) and no rotation")
            if not np.array_equal(shift, _translation(dl, rot).T):
                raise InvalidInputError("under an effect rotation the shift must be the "
                                        f"translation D[0, p] = D[1, q] = 1 for (a, p, q, sense)"
                                        f" = {rot}")
            object.__setattr__(self, "effect_rotation", rot)
        shift.setflags(write=False)
        object.__setattr__(self, "shift", shift)
        object.__setattr__(self, "weight", float(self.weight))
        object.__setattr__(self, "cv_accuracy", float(self.cv_accuracy))

    def __repr__(self) -> str:
        frame = ("rotating" if self.rotation is not None
                 else "effect" if self.effect_rotation is not None
                 else "contact" if self.uses_frame else "raw")
        return (f"ContactFrameSVM(frame={frame}, "
                f"weight={self.weight:g}, sigma={self.sigma:g}, nu={self.nu:g}, "
                f"n_support={len(self.svm.dual_coef_)})")

    @property
    def n_features_in_(self) -> int:
        """Dimension of x = [y^(k); y^(ℓ)]."""
        return self.svm.n_features_in_

    @property
    def sigma(self) -> float:
        """Kernel width σ_s (Eq. 3.9), in units of u."""
        return self.svm.sigma

    @property
    def nu(self) -> float:
        """ν of Eq. 3.12."""
        return self.svm.nu

    @property
    def info_(self):
        """The SVM solve's :class:`pss_opt.opt.SolveInfo`."""
        return self.svm.info_

    @property
    def uses_frame(self) -> bool:
        """Whether u differs from x (a contact frame or a weight)."""
        return bool(self.rotation is not None or self.effect_rotation is not None
                    or np.any(self.shift != 0) or self.weight != 1.0)

    @property
    def _rot(self):
        """The rotating frame for :func:`_to_u`: the cause's, the effect's (tagged), or None."""
        if self.effect_rotation is not None:
            return _Effect(*self.effect_rotation)
        return self.rotation

    @property
    def transform_matrix(self) -> np.ndarray:
        """T, shape (d, d): u = T x (a linear frame only; see :meth:`jacobian`)."""
        if self._rot is not None:
            raise InvalidInputError("a rotating frame is not linear: use jacobian(x) for "
                                    "∂u/∂x at a point")
        dk, dl = self.shift.shape
        T = np.eye(dk + dl)
        T[:dk, dk:] = -self.shift
        T[dk:, dk:] *= self.weight
        return T

    def transform(self, X) -> np.ndarray:
        """u = T x for each row of ``X`` (n, d) or (d,)."""
        points, single = self.svm._points(X)  # x and u have the same dimension
        u = _to_u(points, self.shift, self.weight, self._rot)
        return u[0] if single else u

    def jacobian(self, X) -> np.ndarray:
        """∂u/∂x at each row of ``X``: (n, d, d) or (d, d) (T for a linear frame)."""
        points, single = self.svm._points(X)
        if self._rot is None:
            J = np.broadcast_to(self.transform_matrix, (len(points),) + (points.shape[1],) * 2)
        else:
            J = _rotation_jacobian(points, self.shift.shape[0], self.weight, self._rot)
        return J[0] if single else J

    def decision_function(self, X) -> np.ndarray | float:
        """F_ij(x) at each row of ``X`` (n, d); a float for one (d,)."""
        return self.svm.decision_function(self.transform(X))

    def gradient(self, X) -> np.ndarray:
        """∂F_ij/∂x = (∂u/∂x)ᵀ ∂F_u/∂u at each row of ``X``: (n, d) or (d,)."""
        if self._rot is None:
            return self.svm.gradient(self.transform(X)) @ self.transform_matrix
        return np.einsum("...i,...ij->...j", self.svm.gradient(self.transform(X)),
                         self.jacobian(X))

    def predict(self, X) -> np.ndarray | int:
        """+1 (mode i) where F(x) > 0, else −1 (mode j)."""
        return self.svm.predict(self.transform(X))

    def casadi_expr(self, x):
        """F_ij(x) as a CasADi expression of a column ``x`` (d, 1)."""
        import casadi as ca

        if not isinstance(x, ca.SX | ca.MX | ca.DM) or x.shape != (self.n_features_in_, 1):
            raise InvalidInputError(f"x must be a CasADi column of shape "
                                    f"({self.n_features_in_}, 1), got {getattr(x, 'shape', x)}")
        if self._rot is None:
            return self.svm.casadi_expr(ca.mtimes(ca.DM(self.transform_matrix), x))
        a, (i0, i1), (p, q), sense, others = _layout(self._rot, self.shift.shape[0],
                                                     self.n_features_in_)
        c, s = ca.cos(x[a]), sense * ca.sin(x[a])
        d0, d1 = x[i0] - x[p], x[i1] - x[q]
        return self.svm.casadi_expr(ca.vertcat(c * d0 + s * d1, -s * d0 + c * d1,
                                               *[self.weight * x[r] for r in others]))

    def slice(self, level) -> KernelSVM | ContactFrameSVM:
        """F_ij restricted to y^(ℓ) = ``level``, as a Gaussian expansion on x.

        At a fixed y^(ℓ) = L, ‖T(x − T⁻¹s_c)‖² = ‖y^(k) − (s_c^k + D L)‖² + ‖w L − s_c^ℓ‖²,
        so F is a :class:`KernelSVM` on x with support vectors [s_c^k + D L; L] and weights
        d_c u_c exp(−‖w L − s_c^ℓ‖² / σ_s²); it equals F wherever y^(ℓ) = L (for the
        contour solver, whose kernel form is isotropic in x).

        Under the cause's rotating frame F is no Gaussian expansion on x at any level: the
        slice is a ContactFrameSVM with the same frame and the w y^(ℓ) block folded into the
        weights the same way (equal to F wherever y^(ℓ) = L; dim k ≥ 3, so no contour
        solver). Under the effect's own frame u_k is a rigid motion of y^(k) at a fixed L, so
        the slice is again a :class:`KernelSVM` on x, with support vectors
        [(L_p, L_q) + R(ε L_a) s_c^k; L].
        """
        dk, dl = self.shift.shape
        level = as_finite_array(level, "level", ndim=1, shape=(dl,))
        sv = self.svm.support_vectors_
        damp = np.exp(-np.sum((self.weight * level - sv[:, dk:]) ** 2, axis=1) / self.sigma**2)
        if self.effect_rotation is not None:  # at a fixed y^(ℓ), u_k is a rigid motion of y^(k)
            a, p, q, sense = self.effect_rotation
            c, s = np.cos(level[a]), sense * np.sin(level[a])
            vectors = np.hstack([np.column_stack([c * sv[:, 0] - s * sv[:, 1] + level[p],
                                                  s * sv[:, 0] + c * sv[:, 1] + level[q]]),
                                 np.broadcast_to(level, (len(sv), dl))])
            return replace(self.svm, support_vectors_=vectors,
                           dual_coef_=self.svm.dual_coef_ * damp)
        if self.rotation is not None:
            vectors = np.hstack([sv[:, :dk], np.broadcast_to(self.weight * level, (len(sv), dl))])
            return replace(self, svm=replace(self.svm, support_vectors_=vectors,
                                             dual_coef_=self.svm.dual_coef_ * damp))
        vectors = np.hstack([sv[:, :dk] + level @ self.shift.T,
                             np.broadcast_to(level, (len(sv), dl))])
        return replace(self.svm, support_vectors_=vectors, dual_coef_=self.svm.dual_coef_ * damp)

    def carry(self, y_k, y_l, to) -> np.ndarray:
        """Cause points y^(k) (n, dim k) seen with the effect at y^(ℓ) (n, dim ℓ) or (dim ℓ,),
        moved to where they are relative to the effect at ``to`` (dim ℓ,): y^(k) + D (to − y^(ℓ))
        under a linear frame, the rigid motion of the effect's frame under an effect rotation
        (u is unchanged either way, up to the w y^(ℓ) block)."""
        dk, dl = self.shift.shape
        y_k = as_finite_array(y_k, "y_k")
        y_l = as_finite_array(y_l, "y_l")
        to = as_finite_array(to, "to", ndim=1, shape=(dl,))
        if y_k.shape[-1:] != (dk,) or y_l.shape[-1:] != (dl,):
            raise InvalidInputError(f"carry needs y_k (n, {dk}) and y_l (n, {dl}) or ({dl},), "
                                    f"got shapes {y_k.shape} and {y_l.shape}")
        if self.effect_rotation is None:
            return y_k + (to - y_l) @ self.shift.T
        a, p, q, sense = self.effect_rotation
        y_l = np.broadcast_to(y_l, y_k.shape[:-1] + (len(to),))
        turn = sense * (to[a] - y_l[..., a])
        c, s = np.cos(turn), np.sin(turn)
        d0, d1 = y_k[..., 0] - y_l[..., p], y_k[..., 1] - y_l[..., q]
        return np.stack([to[p] + c * d0 - s * d1, to[q] + s * d0 + c * d1], axis=-1)



# --------------------------------------------------------------------------- the boundary


@dataclass(frozen=True, eq=False)
class ModeBoundary:
    """The boundary between mode i (``source``) and mode j (``target``), sections 3.3, 3.5.

    Attributes
    ----------
    source, target : int
        Modes i and j; j's chain is i's chain plus ``effect``.
    cause, effect : int
        Groups k = T(i) and ℓ = T(j): O^k touches O^ℓ.
    cause_idx, effect_idx : tuple of int
        Indices into **y** of y^(k) and y^(ℓ); x = [y^(k); y^(ℓ)] = y[cause_idx + effect_idx].
    svm : ContactFrameSVM
        F_ij(x) (Eq. 3.10), positive in mode i, evaluated at raw x (its kernel may work on
        the contact frame's coordinates u = T x, see the module notes).
    before, after : ndarray (m, dim k + dim ℓ)
        B^0_ij (free, mode i) and B^1_ij (in contact, mode j) of Eq. 3.8, one row per event.
    levels : ndarray (n_levels, dim ℓ)
        The discretised values y_(b)^(ℓ) (Eq. 3.32) the curves were fitted at.
    curves : tuple of BoundaryCurve or PolylineCurve
        z_ij(s) at each level (section 3.5); ``curves[b].fixed == levels[b]``.
    """

    source: int
    target: int
    cause: int
    effect: int
    cause_idx: tuple[int, ...]
    effect_idx: tuple[int, ...]
    svm: ContactFrameSVM = field(repr=False)
    before: np.ndarray = field(repr=False)
    after: np.ndarray = field(repr=False)
    levels: np.ndarray = field(repr=False)
    curves: tuple[Curve, ...] = field(repr=False)

    def __post_init__(self):
        for name in ("before", "after", "levels"):
            arr = np.array(getattr(self, name), dtype=float)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    @property
    def x_idx(self) -> tuple[int, ...]:
        """Indices into **y** of x = [y^(k); y^(ℓ)]."""
        return self.cause_idx + self.effect_idx

    @property
    def n_events(self) -> int:
        """Number of observed onsets and breaks the boundary was fitted on."""
        return len(self.before)

    def value(self, x) -> np.ndarray | float:
        """F_ij(x) (Eq. 3.10) at x = [y^(k); y^(ℓ)], shape (n, d) or (d,)."""
        return self.svm.decision_function(x)

    def gradient(self, x) -> np.ndarray:
        """∂F_ij/∂x at x, shape (n, d) or (d,)."""
        return self.svm.gradient(x)

    def value_y(self, y) -> np.ndarray | float:
        """F_ij at full observation vectors **y**, shape (n, L_o) or (L_o,)."""
        y = as_finite_array(y, "y")
        if y.ndim not in (1, 2) or y.shape[-1] <= max(self.x_idx):
            raise InvalidInputError(f"y must have shape (n, L_o) or (L_o,) with L_o > "
                                    f"{max(self.x_idx)}, got {y.shape}")
        return self.value(y[..., list(self.x_idx)])

    def level_index(self, y_l) -> int:
        """b = argmin_b ‖y_(b)^(ℓ) − y^(ℓ)‖ (Eq. 3.32)."""
        if len(self.levels) == 0:
            raise InvalidInputError(f"boundary {self.source} -> {self.target} has no curve "
                                    "levels (too few events per level); explore it more")
        y_l = as_finite_array(y_l, "y_l", ndim=1, shape=(len(self.effect_idx),))
        return int(np.argmin(np.linalg.norm(self.levels - y_l, axis=1)))

    def curve_for(self, y_l, level: int | None = None) -> Curve:
        """The curve z_ij(s) of the level nearest to y^(ℓ) (or of level index ``level``),
        carried to y^(ℓ) along the contact frame.

        Under a contact frame D (:class:`ContactFrameSVM`) the boundary at y^(ℓ) is the
        one at the level y_(b)^(ℓ) moved by D (y^(ℓ) − y_(b)^(ℓ)) (up to F's weak
        dependence on w y^(ℓ)), so the curve's nodes are moved by that (under the effect's
        own frame, by the body's rigid motion: :meth:`ContactFrameSVM.carry`); ``fixed``
        becomes y^(ℓ). At the level itself, or without a frame, the stored curve is returned.
        """
        if level is None:
            level = self.level_index(y_l)
        elif not (isinstance(level, int | np.integer) and 0 <= level < len(self.curves)):
            raise InvalidInputError(f"level must be an index in [0, {len(self.curves)}), got "
                                    f"{level!r}")
        curve = self.curves[level]
        y_l = as_finite_array(y_l, "y_l", ndim=1, shape=(len(self.effect_idx),))
        if self.svm.effect_rotation is not None:  # rigidly, with the effect
            if np.array_equal(y_l, curve.fixed):
                return curve
            return replace(curve, nodes=self.svm.carry(curve.nodes, curve.fixed, y_l), fixed=y_l)
        move = self.svm.shift @ (y_l - curve.fixed)
        if not np.any(move):
            return curve
        return replace(curve, nodes=curve.nodes + move, fixed=y_l)

    def parameter(self, y_k, y_l, level: int | None = None) -> np.ndarray | float:
        """Boundary parameter s of the contact position y^(k) (n, dim k) or (dim k,) at y^(ℓ)
        on the curve of the level nearest y^(ℓ) (or of index ``level``, carried there)."""
        y_k = as_finite_array(y_k, "y_k")
        if y_k.ndim not in (1, 2) or y_k.shape[-1] != len(self.cause_idx):
            raise InvalidInputError(f"y_k must have shape (n, {len(self.cause_idx)}) or "
                                    f"({len(self.cause_idx)},), got {y_k.shape}")
        return self.curve_for(y_l, level).nearest_parameter(y_k)

    def s_range(self, y_l) -> tuple[float, float]:
        """The parameter range (0, s_max) of the curve of the level nearest ``y_l``."""
        return 0.0, float(self.curve_for(y_l).s_max)

    def point(self, s, y_l, level: int | None = None) -> np.ndarray:
        """z_ij(s) on the curve of the level nearest to y^(ℓ) (or of index ``level``),
        carried to y^(ℓ) (:meth:`curve_for`): the planner's subgoal."""
        return self.curve_for(y_l, level).z(s)


# --------------------------------------------------------------------------- fitting


def fit_boundaries(log: ExplorationLog | np.ndarray, modes: ModeStructure, *,
                   sigma: float | None = None, nu: float = 1000.0, solver: str = "clarabel",
                   folds: int = 3, breaks: bool = True, min_events: int = 5,
                   level_width: float | None = None,
                   min_level_events: int = 10, n_nodes: int = 9, alpha_ext: float = 1.0,
                   alpha_int: float = 0.3, contour_solver: str = "sqp",
                   strict: bool = False, kinematics: MotionMap | None = None
                   ) -> tuple[ModeBoundary, ...]:
    """Fit F_ij (Eq. 3.8–3.12) and its curves z_ij(s) (section 3.5) for every observed onset.

    Parameters
    ----------
    log : ExplorationLog or array (T, L_o)
        The exploration log (or its observations **y**) that ``modes`` was found on.
    modes : ModeStructure
        From :func:`pss_opt.learn.modes.find_modes` on the same samples.
    sigma : float, optional
        Kernel width σ_s (Eq. 3.9), raw units: the paper's kernel on x with this width, no
        model selection. Default (None): chosen with the kernel's coordinates by
        cross-validation on B_ij (see the module notes).
    nu : float
        ν of Eq. 3.12 (larger: harder margin).
    solver : str
        SVM solver, see ``available_solvers("svm")``.
    folds : int
        Folds of the model selection (≥ 2), or 0: no selection, the paper's kernel on x
        with σ_s = sqrt(tr Cov(B_ij)). Boundaries with fewer than 15 events, or without a
        contact frame (fewer than max(10, 2 dim k dim ℓ) logged contact steps), are not
        selected on; one whose effect has as many coordinates as its cause (at most 2),
        or one coordinate against the cause's two (a body held to a line), takes its
        contact frame on any number of events, when ``folds`` ≥ 2, ``sigma`` is None and
        the frame exists (see the module notes; the rule reads dimensions only).
    breaks : bool
        Also use contact breaks j → i (labels swapped) as boundary data.
    min_events : int
        Boundaries observed fewer times are skipped.
    level_width : float, optional
        Spacing of the levels y_(b)^(ℓ), units of y^(ℓ). Default sqrt(tr Cov(B_ij)) / 4.
    min_level_events : int
        Events within ``level_width`` / 2 needed to make a level.
    n_nodes : int
        L, nodes per curve (Eq. 3.18; the paper uses 8–9). A dim y^(k) = 2 contour that
        cuts across the F = 0 line traced through the contacts gets (L − 1) m + 1, m = 2
        or 4 (see the module notes).
    alpha_ext, alpha_int : float
        α_ext, α_int of the contour energy (Eq. 3.26).
    contour_solver : str
        See ``available_solvers("contour")``.
    strict : bool
        Raise :class:`InvalidInputError` instead of warning when a boundary or a level is
        skipped.
    kinematics : MotionMap, optional
        The learned G_{θ,hand} (``BodySchema.kinematics``). With it and an
        :class:`ExplorationLog`, the hand's blocked steps near the pushes of a body held to
        a line give samples inside it (see the module notes); ``pss.learn`` passes it, so
        without it (or with an array log, which has no θ) such a boundary differs from
        the schema's.

    Returns
    -------
    tuple of ModeBoundary
        Sorted by (source, target).

    Warns
    -----
    BoundaryWarning
        A transition type with fewer than ``min_events`` events, or one without any level
        of ``min_level_events`` events (it is returned without curves).
    """
    Y = as_finite_array(log.y if isinstance(log, ExplorationLog) else log, "log.y", ndim=2)
    if not isinstance(modes, ModeStructure):
        raise InvalidInputError(f"modes must be a ModeStructure (from find_modes), got "
                                f"{type(modes).__name__}")
    if len(modes.mode_of) != len(Y):
        raise InvalidInputError(f"modes was found on {len(modes.mode_of)} samples but the log "
                                f"has {len(Y)}; pass the log find_modes was run on")
    for name, value, low in (("min_events", min_events, 2), ("n_nodes", n_nodes, 3),
                             ("min_level_events", min_level_events, 1), ("folds", folds, 0)):
        if not (isinstance(value, int | np.integer) and value >= low):
            raise InvalidInputError(f"{name} must be an integer >= {low}, got {value!r}")
    if folds == 1:
        raise InvalidInputError("folds must be 0 (no model selection) or >= 2, got 1")
    for name, value in (("sigma", sigma), ("level_width", level_width)):
        if value is not None and not (np.isscalar(value) and np.isfinite(value) and value > 0):
            raise InvalidInputError(f"{name} must be a positive number or None, got {value!r}")
    options = dict(sigma=sigma, nu=nu, solver=solver, folds=int(folds), level_width=level_width,
                   min_level_events=min_level_events, n_nodes=int(n_nodes),
                   alpha_ext=alpha_ext, alpha_int=alpha_int, contour_solver=contour_solver,
                   strict=strict)
    blocked = (_blocked_steps(log, kinematics)
               if kinematics is not None and isinstance(log, ExplorationLog) else None)
    boundaries = []
    for (i, j), (t_free, t_contact, sure) in _events(modes, breaks).items():
        if len(t_free) < min_events:
            _skip(strict, f"boundary {i} -> {j} was observed {len(t_free)} times, fewer than "
                          f"min_events={min_events}; it is skipped (explore more)")
            continue
        cause, effect = modes.modes[j][-2:]
        frame = _contact_frame(Y, modes, cause, effect)
        pressed = None
        if blocked is not None and cause == 0:  # the hand's (group 0's) commanded motion
            alone = np.isin(modes.mode_of[blocked[0]], (i, -1))  # the hand alone, or nothing
            pressed = (blocked[0][alone], blocked[1][alone])
        boundaries.append(_fit_one(Y, i, j, cause, effect, modes.groups[cause],
                                   modes.groups[effect], t_free, t_contact, sure, frame,
                                   mode_of=modes.mode_of,
                                   effect_frame=_effect_frame(Y, modes, cause, effect),
                                   blocked=pressed, **options))
    return tuple(boundaries)


def _skip(strict: bool, message: str) -> None:
    if strict:
        raise InvalidInputError(message)
    warnings.warn(message, BoundaryWarning, stacklevel=4)


def _events(modes: ModeStructure, breaks: bool) -> dict:
    """{(i, j): (free sample indices, in-contact sample indices, sure)} per onset type.

    ``sure`` marks the in-contact samples of contacts that lasted more than one step: the
    hand was touching the body at that sample, not only at some instant of the step.
    """
    parent = {m: modes.modes.index(c[:-1]) for m, c in enumerate(modes.modes)
              if len(c) > 1 and c[:-1] in modes.modes}
    mode_of, n = modes.mode_of, len(modes.mode_of)
    found: dict[tuple[int, int], tuple[list, list, list]] = {}
    for tr in modes.transitions:
        if parent.get(tr.target) == tr.source:  # onset i -> j: free before, contact after
            free, contact, sure = found.setdefault((tr.source, tr.target), ([], [], []))
            free.append(tr.t - 1)
            contact.append(tr.t)
            sure.append(tr.t + 1 < n and mode_of[tr.t + 1] == tr.target)
        elif breaks and parent.get(tr.source) == tr.target:  # break j -> i
            free, contact, sure = found.setdefault((tr.target, tr.source), ([], [], []))
            free.append(tr.t)
            # the last sample surely in contact: t - 2 when the step before it was in
            # contact too (the hand may leave within the last step that moved the body)
            two = tr.t >= 2 and mode_of[tr.t - 2] == tr.source
            contact.append(tr.t - 2 if two else tr.t - 1)
            sure.append(two)
    return {key: (np.array(v[0]), np.array(v[1]), np.array(v[2], dtype=bool))
            for key, v in sorted(found.items())}


def _contact_frame(Y: np.ndarray, modes: ModeStructure, cause: int, effect: int
                   ) -> np.ndarray | None:
    """D (dim k, dim ℓ): the transposed polar factor of the gain A of Δy^(ℓ) ≈ A Δy^(k).

    Fitted over every logged step in which group ``cause`` drives ``effect``; None with
    fewer than max(10, 2 dim k dim ℓ) such steps.
    """
    k, l = list(modes.groups[cause]), list(modes.groups[effect])
    steps = np.flatnonzero(modes.in_contact(cause, effect))
    steps = steps[steps > 0]  # mode_of is -1 at episode starts: no step ends there
    if len(steps) < max(10, 2 * len(k) * len(l)):
        return None
    return polar_gain(Y, steps, k, l).T


def _effect_frame(Y: np.ndarray, modes: ModeStructure, cause: int, effect: int
                  ) -> _Effect | None:
    """(a, p, q, ε) of the effect's own frame for a point cause touching a posed effect
    (dim y^(k) = 2 < dim y^(ℓ)): the candidate in which the cause moves least relative to
    the effect over the logged steps of sustained contact (see the module notes); None
    with fewer than 10 such steps or for other dimensions."""
    k, l = list(modes.groups[cause]), list(modes.groups[effect])
    if len(k) != 2 or len(l) <= 2:
        return None
    drives = modes.in_contact(cause, effect)
    steps = np.flatnonzero(drives[1:] & drives[:-1]) + 1  # contact at t - 1 and t
    if len(steps) < 10:
        return None
    return _steadiest_frame(Y[steps - 1][:, k + l], Y[steps][:, k + l])


def _steadiest_frame(x0: np.ndarray, x1: np.ndarray) -> _Effect:
    """The (a, p, q, ε) whose u_k = R(−ε y^(ℓ)_a)(y^(k) − (y^(ℓ)_p, y^(ℓ)_q)) changes least,
    mean ‖u_k(x1) − u_k(x0)‖², over step pairs x0 → x1 (rows [y^(k); y^(ℓ)], dim k = 2)."""
    dl = x0.shape[1] - 2
    shift = np.zeros((2, dl))
    best, frame = np.inf, None
    for a, p, q, sense in [(a, p, q, sense) for p in range(dl) for q in range(dl) if p != q
                           for a in range(dl) if a not in (p, q) for sense in (1, -1)]:
        cand = _Effect(a, p, q, sense)
        moved = np.mean(np.sum((_to_u(x1, shift, 1.0, cand)[:, :2]
                                - _to_u(x0, shift, 1.0, cand)[:, :2]) ** 2, axis=1))
        if moved < best:
            best, frame = moved, cand
    return frame


def _rest(dk: int, rotation: tuple[int, ...]) -> list[int]:
    """The cause coordinates a rotating frame does not use as its origin (a among them)."""
    return [r for r in range(dk) if r not in rotation[1:3]]


@dataclass(frozen=True)
class _Effect:
    """(a, p, q, ε) of the effect's own rotating frame, indices into y^(ℓ) (see :func:`_to_u`).

    Not a tuple, so that it cannot turn into a cause's frame by accident: ``tuple(...)``
    or unpacking raise; :attr:`indices` gives the plain tuple that is stored.
    """

    a: int
    p: int
    q: int
    sense: int

    @property
    def indices(self) -> tuple[int, int, int, int]:
        return self.a, self.p, self.q, self.sense


def _translation(dk: int, rotation: tuple[int, ...]) -> np.ndarray:
    """D (dk, 2) with D[p, 0] = D[q, 1] = 1: moving y^(k)_p,q with y^(ℓ) keeps u."""
    D = np.zeros((dk, 2))
    D[rotation[1], 0] = D[rotation[2], 1] = 1.0
    return D


def _layout(rotation: tuple[int, int, int, int] | _Effect, dk: int, d: int):
    """Columns of x for either rotating frame, u = [R(−ε x_a)(x_(i0, i1) − x_(p, q));
    w x_others]: (a, (i0, i1), (p, q), ε, others). The cause's frame turns the effect's
    point about the cause's origin (others: the cause's other coordinates, then y^(ℓ));
    the effect's frame turns the cause's point about the effect's origin (others: y^(ℓ))."""
    if isinstance(rotation, _Effect):
        a, p, q, sense = rotation.indices
        return dk + a, (0, 1), (dk + p, dk + q), sense, list(range(dk, d))
    a, p, q, sense = rotation
    return a, (dk, dk + 1), (p, q), sense, _rest(dk, rotation) + list(range(dk, d))


def _to_u(points: np.ndarray, shift: np.ndarray, weight: float,
          rotation: tuple[int, int, int, int] | _Effect | None = None) -> np.ndarray:
    """u(x) for rows x = [y^(k); y^(ℓ)] (:class:`ContactFrameSVM`)."""
    dk = shift.shape[0]
    if rotation is not None:
        a, (i0, i1), (p, q), sense, others = _layout(rotation, dk, points.shape[-1])
        c, s = np.cos(points[..., a]), sense * np.sin(points[..., a])
        d0, d1 = points[..., i0] - points[..., p], points[..., i1] - points[..., q]
        return np.concatenate([np.stack([c * d0 + s * d1, -s * d0 + c * d1], axis=-1),
                               weight * points[..., others]], axis=-1)
    return np.concatenate([points[..., :dk] - points[..., dk:] @ shift.T,
                           weight * points[..., dk:]], axis=-1)


def _rotation_jacobian(points: np.ndarray, dk: int, weight: float,
                       rotation: tuple[int, int, int, int] | _Effect) -> np.ndarray:
    """∂u/∂x (n, d, d) of the rotating frame at rows ``points`` (n, d)."""
    n, d = points.shape
    a, (i0, i1), (p, q), sense, others = _layout(rotation, dk, d)
    c, s = np.cos(points[:, a]), sense * np.sin(points[:, a])
    d0, d1 = points[:, i0] - points[:, p], points[:, i1] - points[:, q]
    J = np.zeros((n, d, d))
    J[:, 0, i0], J[:, 0, i1], J[:, 0, p], J[:, 0, q] = c, s, -c, -s
    J[:, 1, i0], J[:, 1, i1], J[:, 1, p], J[:, 1, q] = -s, c, s, -c
    J[:, 0, a] += sense * (-s * d0 + c * d1)
    J[:, 1, a] += sense * (-c * d0 - s * d1)
    J[:, np.arange(2, d), others] = weight
    return J


def _surface_samples(Y: np.ndarray, mode_of: np.ndarray, j: int, x_idx: list[int], dk: int,
                     shift: np.ndarray, weight: float, rotation: tuple, scale_u: float,
                     free: np.ndarray | None = None, free_gap: float = 0.0,
                     blocked: tuple | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Extra training samples (u, labels) of a posed cause's rotating frame or the
    contact frame of a free or line-held body (see the module notes).

    Every sample t in mode j whose next step is in mode j too (the cause still pushes the
    effect, so at t they touch), at most one per grid cell of ``_SURFACE_CELL`` x
    ``scale_u`` in u (the earliest), labelled −1; and for each its free twin, the effect
    moved ``_SURFACE_OFFSET`` x ``scale_u`` further along its own step into t (a pushed
    body moves along the contact normal, away from the cause), labelled +1; then inner
    twins, the effect moved ``_SURFACE_DEPTH`` x ``scale_u`` against that step, labelled −1,
    as deep as no logged sample (of any mode) lies within ``_SURFACE_TUBE`` x ``scale_u`` of
    them, one per grid cell. With ``free`` (the rows of mode i), the logged samples of
    mode i within ``_SURFACE_NEAR`` x ``scale_u`` of a kept push and at least
    ``free_gap`` x ``scale_u`` from every one, one per grid cell of ``_SURFACE_FREE_CELL``
    x ``scale_u``, are +1 samples too; with ``blocked`` (rows t and
    the cause's commanded motions d_t, :func:`_blocked_steps`), twins of those rows, the
    cause at y^(k)_{t−1} + λ d_t for λ in ``_BLOCKED_REACH`` (where it was sent and could
    not go: the world stops the arm a sub-step short of what blocks it, up to centimetres
    off it, so a fixed depth past the stop can still lie outside) as far as no logged
    sample lies within ``_BLOCKED_TUBE`` x ``scale_u`` of them, are −1 samples
    where they lie inside the body as the kept pushes and inner twins outline it
    (:func:`_between_faces`), one per grid cell of ``_SURFACE_FREE_CELL`` x ``scale_u``.
    Distances and cells are in the rotated block u[:2].
    """
    t = np.flatnonzero(mode_of[1:-1] == j) + 1
    t = t[mode_of[t + 1] == j]
    X = Y[t][:, x_idx]
    step = X[:, dk:] - Y[t - 1][:, x_idx[dk:]]
    length = np.linalg.norm(step, axis=1)
    X, step, length = X[length > 0], step[length > 0], length[length > 0]
    U = _to_u(X, shift, weight, rotation)
    keep = _one_per_cell(U, _SURFACE_CELL * scale_u)
    normal = step[keep] / length[keep, None]
    twin = X[keep].copy()
    twin[:, dk:] += _SURFACE_OFFSET * scale_u * normal

    def inward(depth):
        z = X[keep].copy()
        z[:, dk:] -= depth * scale_u * normal
        return _to_u(z, shift, weight, rotation)

    every = _to_u(Y[:, x_idx], shift, weight, rotation)  # every logged sample, in u
    inner = _inner_twins(inward, _SURFACE_DEPTH, _SURFACE_TUBE * scale_u, every, U.shape[1])
    inner = inner[_one_per_cell(inner, _SURFACE_CELL * scale_u)]
    logged = pressed = np.empty((0, U.shape[1]))
    if free is not None and len(keep):
        logged = _logged_near(_to_u(Y[free][:, x_idx], shift, weight, rotation), U[keep],
                              _SURFACE_NEAR * scale_u, _SURFACE_FREE_CELL * scale_u,
                              gap=free_gap * scale_u)
    if blocked is not None and len(keep) and len(blocked[0]):
        rows, motion = blocked
        at, start = Y[rows][:, x_idx], Y[rows - 1][:, x_idx[:dk]]

        def pressed_in(reach):
            z = at.copy()
            z[:, :dk] = start + reach * motion
            return _to_u(z, shift, weight, rotation)

        pressed = _inner_twins(pressed_in, _BLOCKED_REACH, _BLOCKED_TUBE * scale_u, every,
                               U.shape[1])
        # inside the body as its pushes and their inner twins outline it (not the floor)
        pressed = _between_faces(pressed, np.vstack([U[keep], inner]), shift[:, 0],
                                 _BLOCKED_ACROSS * scale_u)
        pressed = pressed[_one_per_cell(pressed, _SURFACE_FREE_CELL * scale_u)]
    return (np.vstack([U[keep], _to_u(twin, shift, weight, rotation), inner, logged, pressed]),
            np.repeat([-1.0, 1.0, -1.0, 1.0, -1.0],
                      [len(keep), len(keep), len(inner), len(logged), len(pressed)]))


def _blocked_steps(log: ExplorationLog, kinematics: MotionMap
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(rows t, commanded motions d_t (n, dim hand)) of the hand's blocked steps: the joints
    moved at most half the commanded Δθ_t (the arm stopped against something; the log's
    action is taken as what was applied), not an episode's first sample, θ_{t−1} + Δθ_t
    inside the logged joint range (not stopped at a joint limit); d_t = J(θ_{t−1}) Δθ_t is
    the hand's commanded motion through the learned kinematics G_{θ,hand} (Eq. 3.14)."""
    theta, action = log.theta, log.action
    commanded = np.linalg.norm(action, axis=1)
    moved = np.r_[0.0, np.linalg.norm(np.diff(theta, axis=0), axis=1)]
    # a step cut short by the world's sub-steps moves a whole fraction of the command:
    # one stopped halfway is blocked, whatever the round-off
    t = np.flatnonzero(~log.starts & (commanded > 0) & (moved <= (0.5 + 1e-9) * commanded))
    t = t[t > 0]
    goal = theta[t - 1] + action[t]
    inside = np.all((goal >= theta.min(axis=0)) & (goal <= theta.max(axis=0)), axis=1)
    t = t[inside]
    if len(t) == 0:
        return t, np.empty((0, kinematics.Yl_.shape[1]))
    d = np.einsum("nij,nj->ni", kinematics.jacobian(theta[t - 1]), action[t])
    moving = np.linalg.norm(d, axis=1) > 0
    return t[moving], d[moving]


def _one_per_cell(u: np.ndarray, cell: float) -> np.ndarray:
    """Sorted indices of the first row of ``u`` in each grid cell of side ``cell`` of its
    rotated block u[:2] (replays log one contact many times: it counts once)."""
    _, first = np.unique(np.floor(u[:, :2] / cell).astype(np.int64), axis=0,
                         return_index=True)
    return np.sort(first)


def _logged_near(logged_u: np.ndarray, anchors_u: np.ndarray, near: float, cell: float, *,
                 gap: float = 0.0) -> np.ndarray:
    """The rows of ``logged_u`` (logged samples or twins) within ``near`` of an anchor and
    at least ``gap`` from every one, one per grid cell of side ``cell`` (distances and
    cells in the rotated block u[:2])."""
    distance = cKDTree(anchors_u[:, :2]).query(logged_u[:, :2])[0]
    logged_u = logged_u[(distance < near) & (distance >= gap)]
    return logged_u[_one_per_cell(logged_u, cell)]


def _between_faces(points_u: np.ndarray, outline_u: np.ndarray, line: np.ndarray,
                   across: float) -> np.ndarray:
    """The rows of ``points_u`` inside a line-held body as ``outline_u`` (its pushes and
    inner twins) outlines it, in u[:2]: strictly between the outline's extremes along the
    body's line D (the faces that move the body bound it there), and within ``across`` of
    the outline's extent across the line (a body's top is never pushed: its blocked steps
    lie just above the pushes' highest). With one face pushed, the far extreme is the
    deepest inner twin (≤ 1 × the data scale in), not the far face; D is the learned
    frame, tilted 2–9° from the line on case 1, so across a 0.4 m top the across
    coordinate drifts by up to ±32 mm against ``across`` ≈ 17–30 mm, and blocked steps
    over the top's far ends can fall outside."""
    line = line / np.linalg.norm(line)
    frame = np.array([line, [-line[1], line[0]]]).T  # columns: along, across the line
    p, o = points_u[:, :2] @ frame, outline_u[:, :2] @ frame
    inside = ((p[:, 0] > o[:, 0].min()) & (p[:, 0] < o[:, 0].max())
              & (p[:, 1] > o[:, 1].min() - across) & (p[:, 1] < o[:, 1].max() + across))
    return points_u[inside]


def _inner_twins(inward, depths, tube: float, logged_u: np.ndarray, dim: int) -> np.ndarray:
    """The rows u of ``inward(depth)`` for each of ``depths``, each row only as deep as no
    ``logged_u`` sample lies within ``tube`` of it or of a shallower one of its row (in
    u[:2]): where the way in meets a logged sample of any mode, the body has ended (the
    cause was there or passed it)."""
    inner = [np.empty((0, dim))]
    if depths:
        tree = cKDTree(logged_u[:, :2])
        clear = None  # no logged sample yet on the way in
        for depth in depths:
            z = inward(depth)
            near = tree.query(z[:, :2])[0] > tube
            clear = near if clear is None else clear & near
            inner.append(z[clear])
    return np.vstack(inner)


def _effect_surface_samples(Y: np.ndarray, free: np.ndarray, t_free: np.ndarray,
                            t_contact: np.ndarray, x_idx: list[int], shift: np.ndarray,
                            weight: float, rotation: tuple, scale_u: float
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Extra training samples (u, labels) of the effect's own frame (see the module notes).

    For each onset (contact sample t right after the free one t − 1), the cause's step
    relative to the effect d = u_k(t) − u_k(t − 1) (each sample in its own effect pose)
    points into the body. All twins take the effect's pose before the onset (at rest): a
    free twin (+1) at u_k(t) − ``_EFFECT_OFFSET`` x ``scale_u`` d/‖d‖, the contact itself
    (−1), and inner twins (−1) at u_k(t) + ``_EFFECT_DEPTH`` x ``scale_u`` d/‖d‖, as deep as
    no logged sample (of any mode) lies within ``_EFFECT_TUBE`` x ``scale_u`` of the way in.
    The logged samples of mode i (rows ``free``) within ``_EFFECT_NEAR`` x ``scale_u`` of an
    onset's u_k(t), one per grid cell of ``_EFFECT_CELL`` x ``scale_u``, are +1 samples.
    Distances and cells are in the rotated block u_k = u[:2].
    """
    onset = t_contact == t_free + 1
    u0 = _to_u(Y[t_free[onset]][:, x_idx], shift, weight, rotation)
    u1 = _to_u(Y[t_contact[onset]][:, x_idx], shift, weight, rotation)
    step = u1[:, :2] - u0[:, :2]
    length = np.linalg.norm(step, axis=1)
    u0, u1, step = u0[length > 0], u1[length > 0], step[length > 0] / length[length > 0, None]
    if len(u1) == 0:  # breaks only: no approach to follow
        return np.empty((0, u0.shape[1])), np.empty(0)
    at = u0[:, 2:]  # the effect's pose before the onset

    def posed(u_k):
        return np.hstack([u_k, at])

    out = [posed(u1[:, :2] - _EFFECT_OFFSET * scale_u * step), posed(u1[:, :2])]
    labels = [np.ones(len(u1)), -np.ones(len(u1))]
    inner = _inner_twins(lambda depth: posed(u1[:, :2] + depth * scale_u * step),
                         _EFFECT_DEPTH, _EFFECT_TUBE * scale_u,
                         _to_u(Y[:, x_idx], shift, weight, rotation), u1.shape[1])
    logged = _logged_near(_to_u(Y[free][:, x_idx], shift, weight, rotation), u1,
                          _EFFECT_NEAR * scale_u, _EFFECT_CELL * scale_u)
    out += [inner, logged]
    labels += [-np.ones(len(inner)), np.ones(len(logged))]
    return np.vstack(out), np.concatenate(labels)


def _select(before: np.ndarray, after: np.ndarray, dk: int, frame, *, scale: float, nu: float,
            solver: str, folds: int, effect_frame: _Effect | None = None,
            free_body: bool = False) -> tuple[np.ndarray, float, float, float, tuple | None]:
    """(D, w, σ_s, CV accuracy, rotation) of the chosen candidate (see the module notes);
    ``free_body``: the contact frame's candidate only."""
    everything = before, after
    if len(before) > _SELECT_EVENTS:  # a long log (several runs): chosen on a spread subset
        sub = np.linspace(0, len(before) - 1, _SELECT_EVENTS).round().astype(int)
        before, after = before[sub], after[sub]
    n, dl = len(before), before.shape[1] - dk
    candidates = [(frame if use_frame else np.zeros((dk, dl)), weight, factor, None)
                  for use_frame, weight, factor in _CANDIDATES
                  if not (use_frame and frame is None) and not (free_body and not use_frame)]
    if dl == 2 and dk > dl:  # rotating frames (see the module notes)
        rotating = [(_translation(dk, (a, p, q)), weight, factor, (a, p, q, sense))
                    for p in range(dk) for q in range(dk) if p != q
                    for a in range(dk) if a not in (p, q)
                    for sense in (1, -1) for weight, factor in _ROTATING]
        if len(rotating) > _SCREEN_KEEP and n > _SCREEN_EVENTS:
            # screened on every (n / _SCREEN_EVENTS)-th event, the best go on to full CV
            sub = np.linspace(0, n - 1, _SCREEN_EVENTS).round().astype(int)
            score = []
            for c in rotating:
                correct = _cv(before[sub], after[sub], c, scale, nu, solver, folds)[0]
                score.append(-1.0 if correct is None else correct.mean())
            rotating = [rotating[r] for r in np.argsort(score, kind="stable")[::-1][:_SCREEN_KEEP]]
        candidates += rotating
    if effect_frame is not None:  # a point touching a posed body: the effect's own frame
        candidates = [(_translation(dl, effect_frame.indices).T, weight, factor, effect_frame)
                      for weight, factor in _EFFECT]
    chosen, default, turning = None, None, None  # turning: the best rotating frame
    for candidate in candidates:
        shift, weight, _, rotation = candidate
        correct, sigma = _cv(before, after, candidate, scale, nu, solver, folds)
        if correct is None:
            continue
        entry = (shift, weight, sigma, float(correct.mean()), rotation, candidate, correct)
        if default is None:
            default = correct
            chosen = entry
            continue
        if rotation is not None and not isinstance(rotation, _Effect) and \
                (turning is None or entry[3] > turning[3] + 1e-12):
            turning = entry
        gain = correct.mean() - default.mean()
        margin = 0.0 if rotation is not None else _paired_se(correct, default)
        if correct.mean() > chosen[3] + 1e-12 and gain > margin:
            chosen = entry
    if chosen is None:
        return np.zeros((dk, dl)), 1.0, scale, float("nan"), None
    if turning is not None and chosen[4] is None and turning[3] > default.mean() + 1e-12:
        chosen = turning  # a posed cause's own frame, whenever it beats x (module notes)
    shift, weight, sigma, cv, rotation, candidate, _ = chosen
    if len(everything[0]) > n:  # σ_s from the data scale of all the events
        sigma = _sigma(*everything, candidate, scale)
    return shift, weight, sigma, cv, rotation


def _paired_se(a: np.ndarray, b: np.ndarray) -> float:
    """Standard error of the difference in accuracy of two classifiers on the same samples
    (``a``, ``b``: which each classified correctly)."""
    return float(np.sqrt(np.sum((a - b) ** 2)) / len(a))


def _sigma(before: np.ndarray, after: np.ndarray, candidate: tuple, scale: float) -> float:
    """σ_s of a candidate (D, w, factor, rotation): ``factor`` x the data scale of u (of x,
    ``scale``, for the paper's kernel)."""
    shift, weight, factor, rotation = candidate
    if not (rotation is not None or np.any(shift != 0) or weight != 1.0):
        return factor * scale
    u = _to_u(np.vstack([before, after]), shift, weight, rotation)
    return factor * float(np.sqrt(np.sum(np.var(u, axis=0))))


def _cv(before: np.ndarray, after: np.ndarray, candidate: tuple, scale: float, nu: float,
        solver: str, folds: int) -> tuple[np.ndarray | None, float]:
    """(which samples, before then after, the held-out folds classify correctly, σ_s) of
    a candidate (D, w, factor, rotation); None when it cannot be fitted. σ_s is ``factor``
    x the data scale of u (of x for the paper's kernel)."""
    shift, weight, _, rotation = candidate
    n = len(before)
    fold = np.arange(n) % folds
    u_b, u_a = _to_u(before, shift, weight, rotation), _to_u(after, shift, weight, rotation)
    sigma = _sigma(before, after, candidate, scale)
    if sigma == 0.0:
        return None, sigma
    correct = np.zeros(2 * n)
    try:
        for f in range(folds):
            train = fold != f
            svm = fit_svm(np.vstack([u_b[train], u_a[train]]),
                          np.repeat([1.0, -1.0], train.sum()), sigma=sigma, nu=nu,
                          solver=solver)
            correct[:n][~train] = svm.decision_function(u_b[~train]) > 0
            correct[n:][~train] = svm.decision_function(u_a[~train]) < 0
    except SolverError:
        return None, sigma
    return correct, sigma


def _fit_one(Y, i, j, cause, effect, cause_idx, effect_idx, t_free, t_contact, sure, frame, *,
             mode_of, effect_frame=None, blocked=None, sigma, nu, solver, folds, level_width,
             min_level_events, n_nodes, alpha_ext, alpha_int, contour_solver, strict
             ) -> ModeBoundary:
    x_idx = list(cause_idx) + list(effect_idx)
    dk, dl = len(cause_idx), len(effect_idx)
    before, after = Y[t_free][:, x_idx], Y[t_contact][:, x_idx]
    X = np.vstack([before, after])
    labels = np.repeat([1.0, -1.0], len(before))
    scale = float(np.sqrt(np.sum(np.var(X, axis=0))))  # the data scale sqrt(tr Cov(B_ij))
    if scale == 0.0:
        raise InvalidInputError(f"boundary {i} -> {j}: all samples are identical")
    shift, weight, cv, rotation = np.zeros((dk, dl)), 1.0, float("nan"), None
    # a body that moves wherever the cause pushes it (as many coordinates, no pose), or one
    # held to a line and pushed by a point in the plane (the module notes)
    line_body = dl == 1 and dk == 2
    free_body = ((dk == dl <= 2 or line_body) and sigma is None and folds >= 2
                 and frame is not None)
    if sigma is None:
        sigma = scale
        if folds >= 2 and (len(before) >= _CV_MIN_EVENTS or free_body) and frame is not None:
            shift, weight, sigma, cv, rotation = _select(before, after, dk, frame, scale=scale,
                                                         nu=nu, solver=solver, folds=folds,
                                                         effect_frame=effect_frame,
                                                         free_body=free_body)
            free_body = free_body and bool(np.any(shift != 0))  # not if every CV fit failed
    effect_rotation = rotation.indices if isinstance(rotation, _Effect) else None
    U = _to_u(X, shift, weight, rotation)
    scale_u = float(np.sqrt(np.sum(np.var(U, axis=0))))  # the data scale of u
    posed = rotation is not None and effect_rotation is None
    if posed or free_body:
        # a posed cause or a free or line-held body: the contact surface, sampled along
        # the pushes
        weight = weight * _SURFACE_WEIGHT
        U = _to_u(X, shift, weight, rotation)
        extra, extra_labels = _surface_samples(Y, mode_of, j, x_idx, dk, shift, weight,
                                               rotation, scale_u,
                                               free=mode_of == i if line_body or posed else None,
                                               free_gap=_SURFACE_FREE_GAP if posed else 0.0,
                                               blocked=blocked if line_body else None)
        U, labels = np.vstack([U, extra]), np.concatenate([labels, extra_labels])
        sigma = _SURFACE_SIGMA * scale_u
    elif effect_rotation is not None:  # a posed effect: its surface sampled along the onsets
        extra, extra_labels = _effect_surface_samples(Y, mode_of == i, t_free, t_contact,
                                                      x_idx, shift, weight, rotation, scale_u)
        U, labels = np.vstack([U, extra]), np.concatenate([labels, extra_labels])
    svm = ContactFrameSVM(fit_svm(U, labels, sigma=sigma, nu=nu, solver=solver), shift, weight,
                          cv, None if effect_rotation else rotation, effect_rotation)

    levels, curves = _fit_curves(svm, Y, i, j, cause_idx, effect_idx, after, before[:, dk:],
                                 sure, scale=scale, level_width=level_width,
                                 min_level_events=min_level_events, n_nodes=n_nodes,
                                 alpha_ext=alpha_ext, alpha_int=alpha_int,
                                 contour_solver=contour_solver, strict=strict)
    return ModeBoundary(i, j, cause, effect, tuple(cause_idx), tuple(effect_idx), svm,
                        before, after, levels, curves)


def _fit_curves(svm, Y, i, j, cause_idx, effect_idx, after, y_l, sure, *, scale, level_width,
                min_level_events, n_nodes, alpha_ext, alpha_int, contour_solver, strict
                ) -> tuple[np.ndarray, tuple]:
    """Levels y_(b)^(ℓ) (Eq. 3.32) and one curve z_ij(s) per level (section 3.5).

    ``y_l`` is the effect's configuration at each event (the free sample's), ``after`` the
    events' in-contact samples x and ``sure`` which of them are sure (see the module notes).
    """
    dk = len(cause_idx)
    width = scale / 4 if level_width is None else level_width
    levels, member = _levels(y_l, width, min_level_events)
    if len(levels) == 0:
        # Too few events anywhere for a level: one level at the most frequent contact
        # configuration, so that planning and reachable regions still have a boundary.
        _skip(strict, f"boundary {i} -> {j}: no value of y^(ℓ) was seen in "
                      f"{min_level_events} events (min_level_events); one level is "
                      f"fitted from the {len(y_l)} events")
        levels, member = _levels(y_l, width, 1)
        keep = int(np.argmax(np.bincount(member[member >= 0], minlength=len(levels))))
        levels, member = levels[keep:keep + 1], np.where(member == keep, 0, -1)
    curves, kept = [], []
    for b, level in enumerate(levels):
        at_level = svm.slice(level)  # F at y^(ℓ) = level, an isotropic expansion on x
        mine = member == b
        if np.count_nonzero(mine & sure) >= _MIN_SURE:
            mine &= sure  # one-step contacts may lie off the surface: not the curve's ends
        # carried to the level along the contact frame first (zero shift: unchanged)
        samples = _project(at_level, svm.carry(after[mine, :dk], after[mine, dk:], level),
                           level, scale)
        if len(samples) == 0:
            _skip(strict, f"boundary {i} -> {j}: no contact sample could be projected onto "
                          f"F = 0 at level {np.round(level, 4).tolist()}; the level is dropped "
                          f"(the SVM boundary may be degenerate: try another sigma or nu)")
            continue
        # where the cause has been, relative to the effect as it is at this level
        visited = svm.carry(Y[:, list(cause_idx)], Y[:, list(effect_idx)], level)
        curves.append(_curve(at_level, samples, level, n_nodes, alpha_ext, alpha_int,
                             contour_solver, scale, strict, visited))
        kept.append(b)
    return levels[kept].reshape(len(kept), levels.shape[1]), tuple(curves)


def _levels(y_l: np.ndarray, width: float, min_count: int) -> tuple[np.ndarray, np.ndarray]:
    """Levels y_(b)^(ℓ) and each event's level (-1: none within ``width``).

    Greedy clustering that never splits a cluster: the event with the most neighbours
    within width/2 founds a level (the median of those neighbours), which are removed;
    repeat while a founder has ``min_count`` events. Loops over levels, not samples.
    """
    near = np.linalg.norm(y_l[:, None] - y_l[None], axis=2) <= width / 2
    free = np.ones(len(y_l), dtype=bool)
    levels = []
    while free.any():
        counts = (near & free[None]).sum(axis=1) * free
        best = int(np.argmax(counts))
        if counts[best] < min_count:
            break
        members = near[best] & free
        levels.append(np.median(y_l[members], axis=0))
        free &= ~members
    levels = np.array(levels).reshape(len(levels), y_l.shape[1])
    levels = levels[np.argsort(levels.sum(axis=1), kind="stable")]  # order-free ordering
    if len(levels) == 0:
        return levels, np.full(len(y_l), -1)
    dist = np.linalg.norm(y_l[:, None, :] - levels[None], axis=2)
    member = np.argmin(dist, axis=1)
    member[dist[np.arange(len(y_l)), member] > width] = -1
    return levels, member


def _project(svm: KernelSVM, y_k: np.ndarray, level: np.ndarray, scale: float,
             reach: float = 1.0) -> np.ndarray:
    """Points y^(k) moved onto F([y^(k); level]) = 0 by Newton steps along ∇_k F.

    ``scale`` is the data scale sqrt(tr Cov(B_ij)), whatever σ_s is. Steps are capped at
    scale/4; points that do not converge, or end further than ``reach`` x ``scale`` from
    where they started (they ran off to another part of the zero set), are dropped.
    """
    dk = y_k.shape[1]
    p = y_k.copy()
    fixed = np.broadcast_to(level, (len(p), len(level)))
    for _ in range(_PROJECT_ITER):
        x = np.hstack([p, fixed])
        f, g = svm.decision_function(x), svm.gradient(x)[:, :dk]
        step = -(f / np.maximum((g * g).sum(axis=1), 1e-300))[:, None] * g
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        p = p + step * np.minimum(1.0, 0.25 * scale / np.maximum(norm, 1e-300))
    x = np.hstack([p, fixed])
    residual = np.abs(svm.decision_function(x)) / np.maximum(
        np.linalg.norm(svm.gradient(x)[:, :dk], axis=1), 1e-300)
    ok = (residual < 1e-6 * scale) & (np.linalg.norm(p - y_k, axis=1) < reach * scale)
    return p[ok]


def _curve(svm, samples, level, n_nodes, alpha_ext, alpha_int, contour_solver, scale,
           strict, visited=None) -> Curve:
    """z_ij(s) at one level from its projected contact samples (see the module notes).

    ``svm`` is F at this level (:meth:`ContactFrameSVM.slice`), ``scale`` the data scale.
    """
    dk = samples.shape[1] if samples.ndim == 2 else 0
    if len(samples) == 0:
        raise InvalidInputError("no contact sample could be projected onto the boundary at "
                                f"level {level}; the SVM boundary may be degenerate "
                                "(try a different sigma or nu)")
    if dk == 1:
        return PolylineCurve(np.median(samples, axis=0, keepdims=True), level)
    if dk == 2:
        chain = _zero_contour(svm, samples, level, scale, visited)
    else:
        centred = samples - samples.mean(axis=0)
        axis = np.linalg.svd(centred, full_matrices=False)[2][0]
        axis *= np.sign(axis[np.argmax(np.abs(axis))])
        chain = samples[np.argsort(centred @ axis, kind="stable")]
        window = max(1, len(chain) // n_nodes)
        kernel = np.ones(window) / window
        chain = np.column_stack([np.convolve(chain[:, c], kernel, mode="valid")
                                 for c in range(dk)])
    if len(chain) < 2:
        return PolylineCurve(chain[:1], level)
    nodes0 = _respace(chain, n_nodes)
    flip = bool(nodes0[-1].sum() < nodes0[0].sum())
    if flip:  # start at the end with the smaller coordinate sum
        nodes0 = nodes0[::-1]
    if dk == 2:
        return _contour(svm, chain, nodes0, level, alpha_ext, alpha_int, contour_solver, scale,
                        strict, flip=flip)
    return _dense_polyline(svm, chain, nodes0, level, scale, flip=flip)


def _contour(svm, chain, nodes0, level, alpha_ext, alpha_int, contour_solver, scale, strict, *,
             flip: bool) -> Curve:
    """The dim y^(k) = 2 curve: the active contour (Eq. 3.18–3.30) from ``nodes0`` on the
    traced F = 0 line ``chain``, with (L − 1) m + 1 nodes, m in :data:`_CONTOUR_SUBDIVIDE`,
    while it cuts across part of that line (see the module notes)."""
    for m in _CONTOUR_SUBDIVIDE:
        nodes = _subdivided(chain, nodes0, m, flip)
        try:
            curve = fit_contour(svm, level, nodes, alpha_ext=alpha_ext, alpha_int=alpha_int,
                                solver=contour_solver)
        except SolverError as exc:
            # the traced zero contour is itself a boundary curve, only less smooth
            _skip(strict, f"the contour at level {level} did not converge ({exc}); the "
                          f"traced F = 0 polyline is used instead")
            return PolylineCurve(nodes, level)
        off = float(_polyline_distance(curve.nodes, chain).max())
        if off > _MAX_OFF * scale:  # the solver found another part of F = 0, off the data
            _skip(strict, f"the contour at level {level} left the F = 0 line traced through "
                          f"the contact samples by {off:.3g} (more than {_MAX_OFF:g} x the "
                          f"data scale {scale:.3g}); the traced polyline is used instead")
            return PolylineCurve(nodes, level)
        dense = curve.z(np.linspace(0.0, curve.s_max, 16 * len(curve.nodes)))
        cut = float(_polyline_distance(chain, dense).max())
        if cut <= _MAX_OFF * scale:
            return curve
    _skip(strict, f"the contour at level {level} with {len(nodes)} nodes still cuts across "
                  f"the F = 0 line traced through the contact samples (by {cut:.3g}, more "
                  f"than {_MAX_OFF:g} x the data scale {scale:.3g}); the traced polyline is "
                  f"used instead")
    return PolylineCurve(nodes, level)


def _chord_residual(svm, nodes: np.ndarray, level: np.ndarray) -> float:
    """Largest |F| / ‖∇_k F‖ at the quarter points of a polyline's segments at ``level``."""
    t = np.array([0.25, 0.5, 0.75])[:, None, None]
    points = (nodes[:-1] + t * np.diff(nodes, axis=0)).reshape(-1, nodes.shape[1])
    x = np.hstack([points, np.broadcast_to(level, (len(points), len(level)))])
    grad = np.linalg.norm(svm.gradient(x)[:, :nodes.shape[1]], axis=1)
    return float(np.max(np.abs(svm.decision_function(x)) / np.maximum(grad, 1e-300)))


def _dense_polyline(svm, chain, nodes0, level, scale, *, flip: bool) -> PolylineCurve:
    """The dim y^(k) ≥ 3 curve: ``nodes0`` projected onto F = 0, subdivided while its chords
    leave F = 0 (see the module notes).

    The chain is respaced into (L − 1) m + 1 nodes by arc length, m in :data:`_SUBDIVIDE`
    (node k m is node k of m = 1, so s/m is the parameter of the L-node curve), each
    projected onto F = 0, until every chord's quarter points lie within :data:`_CHORD_TOL`
    x the data scale of F = 0 (|F| / ‖∇_k F‖); else the m with the smallest such residual,
    whose chords still off F = 0 are replaced by walks along it (:func:`_walk`) where one
    reaches the chord's far node.
    """
    best = None
    for m in _SUBDIVIDE:
        nodes = _subdivided(chain, nodes0, m, flip)
        projected = _project(svm, nodes, level, scale, _NODE_REACH)
        if len(projected) < 2:
            if best is None:
                best = (np.inf, nodes0)
            continue
        residual = _chord_residual(svm, projected, level)
        if best is None or residual < best[0]:
            best = (residual, projected)
        if residual <= _CHORD_TOL * scale:
            break
    nodes = best[1]
    if np.isfinite(best[0]) and best[0] > _CHORD_TOL * scale:
        step = float(np.clip(np.median(np.linalg.norm(np.diff(nodes, axis=0), axis=1)),
                             1e-3 * scale, _WALK_STEP * scale))
        pieces = [nodes[:1]]
        for a, b in zip(nodes[:-1], nodes[1:], strict=True):
            if _chord_residual(svm, np.array([a, b]), level) > _CHORD_TOL * scale:
                pieces.append(_walk(svm, a, b, level, scale, step))
            pieces.append(b[None])
        nodes = np.vstack(pieces)
    return PolylineCurve(nodes, level)


def _walk(svm, start: np.ndarray, goal: np.ndarray, level: np.ndarray, scale: float,
          step: float) -> np.ndarray:
    """Points on F = 0 from ``start`` toward ``goal`` (both on it, excluded), ``step`` apart.

    Each step goes along the part of (goal − z) tangent to F = 0 and is projected back
    onto it by Newton steps along ∇_k F. Empty when F = 0 does not lead there within
    3 ‖goal − start‖ / step steps (two pieces of F = 0: the chord is kept).
    """
    dk, z, path = len(start), start.copy(), []
    for _ in range(int(np.ceil(3 * np.linalg.norm(goal - start) / step))):
        d = goal - z
        if np.linalg.norm(d) <= step:
            return np.array(path).reshape(len(path), dk)
        g = svm.gradient(np.concatenate([z, level])[None])[0, :dk]
        t = d - (d @ g) / max(g @ g, 1e-300) * g
        if np.linalg.norm(t) < 1e-9:
            break
        z = z + step * t / np.linalg.norm(t)
        for _ in range(_PROJECT_ITER):
            x = np.concatenate([z, level])[None]
            f, g = float(svm.decision_function(x)[0]), svm.gradient(x)[0, :dk]
            if abs(f) <= 1e-9 * scale * np.linalg.norm(g):
                break
            z = z - f / max(g @ g, 1e-300) * g
        else:
            break
        path.append(z.copy())
    return np.empty((0, dk))


def _zero_contour(svm, samples: np.ndarray, level: np.ndarray, scale: float,
                  visited: np.ndarray | None = None) -> np.ndarray:
    """The piece of F([y^(k); level]) = 0 that the observed samples cover, as a polyline.

    F is evaluated on a grid around the samples (padded by ``scale``: with ``scale``/2 an
    F = 0 running 15 cm over the box's top, case 1 seed 6, left the grid and split into
    two lines, and the curve lost the far side of the box) and its zero
    contour traced (contourpy, which matplotlib uses); the contour line nearest to most
    samples is kept and cut to the arc they span (on a closed line: all but one gap
    between samples, the widest, or with ``visited`` (the cause's logged positions at
    this level) the one running furthest from them if that is over ``scale``/4:
    :func:`_least_visited_gap`).
    """
    from contourpy import contour_generator

    low, high = samples.min(axis=0) - scale, samples.max(axis=0) + scale
    axes = [np.linspace(low[c], high[c], _GRID) for c in range(2)]
    gx, gy = np.meshgrid(*axes)
    grid = np.column_stack([gx.ravel(), gy.ravel(), np.broadcast_to(level, (gx.size, len(level)))])
    values = svm.decision_function(grid).reshape(gx.shape)
    lines = [line for line in contour_generator(gx, gy, values).lines(0.0) if len(line) > 1]
    if not lines:
        return samples[:1]
    nearest = np.array([np.min(np.linalg.norm(samples[:, None] - line[None], axis=2), axis=1)
                        for line in lines])  # (n_lines, n_samples)
    line = lines[int(np.argmax(np.bincount(np.argmin(nearest, axis=0), minlength=len(lines))))]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    at = np.sort(arc[np.argmin(np.linalg.norm(samples[:, None] - line[None], axis=2), axis=1)])
    start, stop = at[0], at[-1]
    if np.allclose(line[0], line[-1]):  # closed: the samples span all but the widest gap
        gaps = np.diff(np.append(at, at[0] + arc[-1]))
        widest = int(np.argmax(gaps))
        if visited is not None and len(gaps) > 1:
            widest = _least_visited_gap(line, arc, at, gaps, visited, scale / 4)
        start, stop = at[(widest + 1) % len(at)], at[widest]
        if stop < start:
            stop += arc[-1]
        line = np.vstack([line, line[1:]])  # unrolled twice, for a span across the seam
        arc = np.concatenate([arc, arc[-1] + arc[1:]])
    inside = (arc > start) & (arc < stop)
    piece_arc = np.concatenate([[start], arc[inside], [stop]])
    return np.column_stack([np.interp(piece_arc, arc, line[:, c]) for c in range(2)])


def _least_visited_gap(line, arc, at, gaps, visited, far_enough) -> int:
    """The gap between samples along a closed line to cut (see :func:`_zero_contour`).

    The widest gap, unless some gap runs further than ``far_enough`` from every place the
    cause was ever observed at (``visited``): then the one running furthest from them.
    """
    far = cKDTree(visited).query(line)[0]  # each line point's distance from the visited
    pos = np.searchsorted(np.append(at, at[0] + arc[-1]), arc, side="right") - 1
    pos = np.where(arc < at[0], len(gaps) - 1, pos)  # before the first sample: the last gap
    score = np.zeros(len(gaps))
    np.maximum.at(score, np.clip(pos, 0, len(gaps) - 1), far)
    if score.max() > far_enough:
        return int(np.argmax(score))
    return int(np.argmax(gaps))


def _polyline_distance(points: np.ndarray, chain: np.ndarray) -> np.ndarray:
    """Distance of each of ``points`` (n, d) from the polyline through ``chain`` (m, d)."""
    if len(chain) == 1:
        return np.linalg.norm(points - chain[0], axis=1)
    a, seg = chain[:-1], np.diff(chain, axis=0)  # (m-1, d)
    rel = points[:, None, :] - a[None]  # (n, m-1, d)
    t = np.clip((rel * seg).sum(-1) / np.maximum((seg * seg).sum(-1), 1e-300), 0.0, 1.0)
    return np.sqrt(((rel - t[..., None] * seg) ** 2).sum(-1).min(axis=1))


def _subdivided(chain: np.ndarray, nodes0: np.ndarray, m: int, flip: bool) -> np.ndarray:
    """``nodes0`` (L nodes along ``chain``, reversed if ``flip``) with (L − 1) m + 1 nodes:
    the chain respaced, in the same direction (m = 1: ``nodes0`` itself)."""
    if m == 1:
        return nodes0
    nodes = _respace(chain, (len(nodes0) - 1) * m + 1)
    return nodes[::-1] if flip else nodes


def _respace(chain: np.ndarray, n_nodes: int) -> np.ndarray:
    """``n_nodes`` points evenly spaced by arc length along the polyline ``chain``."""
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(chain, axis=0), axis=1))])
    at = np.linspace(0.0, arc[-1], n_nodes)
    return np.column_stack([np.interp(at, arc, chain[:, c]) for c in range(chain.shape[1])])
