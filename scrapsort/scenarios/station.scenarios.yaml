# Named scenarios of the sort station. Each entry is a Scenario (scrapsort/scenario.py); fields
# left out keep their defaults. Entries reuse one another with YAML anchors and merge keys.

# The default episode: 20 mixed Cu/CuAl pieces dropped as a pile, seed 0, the best policy.
default: &default
  random_seed: 0
  num_pieces: 20
  scrap:
    class_fractions: {Cu: 0.5, CuAl: 0.5}
  episode:
    policy: oracle

# A short episode for tests and quick looks: 4 pieces scattered over the tray.
small:
  <<: *default
  num_pieces: 4
  pile:
    kind: scattered
    settle_time: 1.0
  episode:
    policy: oracle
    max_actions: 12
