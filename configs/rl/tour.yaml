# shaping/AsteroidTour-v0's settings (shaping.missions.tour.TourSettings), as the defaults:
# `shaping-rl tour train|evaluate --settings configs/rl/tour.yaml`.
catalogue: neas-sbdb            # the shipped SBDB export, or a path to any SBDB CSV
departure_window: ["2030-01-01", "2035-01-01"]
epoch_step_days: 10
tof_days: [300, 500, 700, 900]
stay_days: [30, 120]
mission_days: 3650
candidates: 8
spacecraft:
  mass_kg: 1500
  dry_mass_kg: 600
  thrust_n: 0.6
  isp_s: 3500
