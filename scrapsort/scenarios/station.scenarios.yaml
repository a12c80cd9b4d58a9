# Named scenarios of the sort station. Each entry is a Scenario (scrapsort/scenario.py); fields
# left out keep their defaults. Entries reuse one another with YAML anchors and merge keys.

# The default episode: 20 mixed Cu/CuAl pieces dropped as a pile, seed 0, the best policy
# (it grasps the pieces the network is sure of first, episode.push_grasp.prefer_class_score),
# sorting with what the camera sees (the shipped Mask R-CNN; its close look is opt-in,
# `perception: {close_look: shipped}`: in the Sec. VI-D trials it let more mixed multi-picks
# into the CuAl bin than it saved single pieces, README, Sec. VI-D).
default: &default
  random_seed: 0
  num_pieces: 20
  scrap:
    class_fractions: {Cu: 0.5, CuAl: 0.5}
  perception:
    detector: maskrcnn
  episode:
    policy: gn

# A short episode for tests and quick looks: 4 pieces scattered over the tray, the
# ground-truth detector (exact masks and classes).
small:
  <<: *default
  num_pieces: 4
  perception:
    detector: ground_truth
  pile:
    kind: scattered
    settle_time: 1.0
  episode:
    policy: oracle
    max_actions: 12

# ---------------------------------------------------------------------------------------------
# Dataset presets for `scrapsort dataset` (paper Sec. VI). Each holds the scrap classes, the
# image counts and the domain randomization of one experiment.

# Table I: Cu vs CuAl, 100 train / 40 test images, spread by hand (mostly apart). The paper's
# set has about twice as many Cu as CuAl pieces (168 : 81).
cu-cual: &cu-cual
  <<: *default
  scrap:
    class_fractions: {Cu: 2.0, CuAl: 1.0}
  dataset:
    images: 140
    test_fraction: 0.2857142857142857
    pieces_per_image: [2, 6]
    spreads: {sparse: 0.6, touching: 0.3, overlapping: 0.1}

# The same scrap from a new batch under other lights: more oxidised and dirtier, warmer and
# dimmer light from more directions. Train on cu-cual, test on this.
cu-cual-new-batch:
  <<: *cu-cual
  scrap:
    class_fractions: {Cu: 2.0, CuAl: 1.0}
    appearance: {tint: [1.06, 0.96, 0.9]}
  dataset:
    images: 140
    test_fraction: 0.2857142857142857
    pieces_per_image: [2, 6]
    spreads: {sparse: 0.6, touching: 0.3, overlapping: 0.1}
    appearance:
      oxidation: [0.45, 0.8]
      dirt: [0.25, 0.55]
      roughness: [0.4, 0.6]
      tint: [0.9, 1.08]
    lighting:
      light_count: [2, 3]
      intensity: [0.6, 1.0]
      color_temperature: [3000.0, 4500.0]
      max_tilt_degrees: 45.0

# Sec. VI-B: aluminium, copper and brass under several lighting conditions (300 images).
# The shipped network knows Cu and CuAl only, so its episodes use the ground-truth detector.
al-cu-brass-lighting:
  <<: *default
  perception:
    detector: ground_truth
  scrap:
    class_fractions: {Cu: 1.0, Al: 1.0, brass: 1.0}
  bins:
    - {piece_class: Cu, center: [0.05, 0.40], color: [0.72, 0.45, 0.2, 1.0]}
    - {piece_class: Al, center: [0.05, -0.40], color: [0.6, 0.6, 0.62, 1.0]}
    - {piece_class: brass, center: [0.85, 0.40], color: [0.78, 0.64, 0.3, 1.0]}
  dataset:
    images: 300
    test_fraction: 0.2
    pieces_per_image: [3, 8]
    spreads: {sparse: 0.5, touching: 0.3, overlapping: 0.2}
    lighting:
      light_count: [1, 3]
      intensity: [0.5, 1.4]
      color_temperature: [2700.0, 9000.0]
      max_tilt_degrees: 50.0

# Sec. VI-C: stator parts, enamelled copper coils vs silicon steel; alike in colour, different
# in texture. 100 labeled images as the paper, plus 25 for testing.
stator:
  <<: *default
  perception:
    detector: ground_truth  # As al-cu-brass-lighting.
  scrap:
    class_fractions: {coil: 0.6, steel: 0.4}
    longest_dimension_range: [0.035, 0.065]
  bins:
    - {piece_class: coil, center: [0.05, 0.40], color: [0.5, 0.35, 0.2, 1.0]}
    - {piece_class: steel, center: [0.05, -0.40], color: [0.4, 0.4, 0.42, 1.0]}
  dataset:
    images: 125
    test_fraction: 0.2
    pieces_per_image: [2, 6]
    spreads: {sparse: 0.5, touching: 0.3, overlapping: 0.2}
