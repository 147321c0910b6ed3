# The anchor's simulation (Solanki, Bopardikar, Tan, IEEE/ASME TMECH; public code
# pratapbhanusolanki/tmech2021), as ANCHORS = shared/field/ANCHORS.md §1 reads it: y = Ad g(ψ_rx)
# h(ψ_tx) e^(-cd)/d² + noise, Ad = 3, c = 1/36 1/m, Gaussian LED 11° / receiver 15° profiles,
# noise std 5.15e-4 V, 0.5 s per iteration, 300 iterations, 0.92-5.06 m, 10° initial offset.
# ROS 2 params-file format, read over config/paper.yaml. Angles in rad; comments in degrees.
# "assumption" marks what their simulation does not define (it has no bits and an exact motor).
/**:
  ros__parameters:
    world:
      model: field
    sample_period_s: 0.5            # one iteration (ANCHORS §1)
    steps: 300                      # iterations per run (ANCHORS §1)
    seed: 0
    field:
      geometry_substeps: 10         # gimbal/geometry every 50 ms within the 0.5 s iteration
      messages:
        slots: 5                    # [s_next (2), u (2), y]: the scanning agent's message
      water:
        type: custom
        attenuation_per_m: 0.027777777778   # c = 1/36 1/m (ANCHORS §1)
      link:
        data_rate_bit_per_s: 99000.0        # ≈ 99 kbit/s of their underwater link (ANCHORS §1,
                                            # IROS 2020 data)
        fec_ber_limit: 3.8e-3               # HD-FEC (ANCHORS §3)
      ambient:
        background_power_w: 0.0             # none in their model
      fading:
        enabled: false                      # none in their model
        scintillation_index: 0.0
        coherence_time_s: 0.01
        points_per_coherence_time: 2.0
        direction_correlation: 0.0
      bubbles:
        enabled: false                      # none in their model
        rate_per_s: 0.0
        duration_s: 0.02
        depth_db: 20.0
        shared: true
      led:
        pattern: gaussian
        width_rad: 0.19198621772    # 11°: h(ψ) = exp(-(ψ/11°)²) (ANCHORS §1)
        lambertian_order: 1.0
        intensity_w_per_sr: 1.0     # with the receiver and front end below: Ad = I A ℛ R_F
                                    # post_gain = 1 × 1e-4 × 0.5 × 6e4 × 1 = 3 V·m² (only Ad
                                    # is published; the split is ours)
      receiver:
        pattern: gaussian
        width_rad: 0.26179938780    # 15°: g(ψ) = exp(-(ψ/15°)²) (ANCHORS §1)
        lambertian_order: 1.0
        fov_rad: 0.52359877560
        area_m2: 1.0e-4
      frontend:
        model: direct_voltage       # y in V with additive noise (ANCHORS §1)
        responsivity_a_per_w: 0.5
        transimpedance_ohm: 6.0e+4
        post_gain: 1.0
        bandwidth_hz: 99000.0       # not used by direct_voltage
        dark_current_a: 0.0
        amplifier_noise_a_per_sqrt_hz: 0.0
        temperature_k: 293.15
        adc_bits: 0                 # no quantisation; y clipped at 0 as their code does
        adc_full_scale_v: 10.0
        vd_window_s: 0.05           # y read in the last 50 ms of the iteration, gimbal at rest
                                    # (their motors move instantly; docs/anchor.md §8): a 10°
                                    # step at 120°/s, 600°/s² ends after 0.28 s
        vd_noise_std_v: 5.15e-4     # simulated measurement noise std (ANCHORS §1)
        bit_noise_std_v: 0.0107088082   # assumption (their simulation has no bits): the aligned
                                        # BER at 5.06 m is 1e-6, V₁ = Ad e^(-cd)/d² = 0.1018 V,
                                        # σ_bit = V₁ / (2 Q(1e-6)⁻¹) = V₁ / 9.507
      gimbal:
        rate_limit_rad_per_s: [2.0943951024, 2.0943951024]    # 120°/s (assumption: their motor
        accel_limit_rad_per_s2: [10.471975512, 10.471975512]  # moves any commanded step within
                                                              # an iteration; 600°/s²)
        joint_lower_rad: [-6.2831853072, -1.5707963268]   # pan ±360°: never binding, as
        joint_upper_rad: [6.2831853072, 1.5707963268]     # their motors (which may wrap)
        command_latency_s: 0.0      # their simulation applies the move in the same iteration
        encoder_noise_std_rad: 0.0  # their actuator noise never reaches the motors (ANCHORS §1)
        encoder_resolution_rad: 0.0
        initial_error_rad: 0.17453292520    # 10° per robot (issue 14 item 7; their exact
        initial_error_direction: random     # draws differ, see ANCHORS §1 "Protocol")
      imu:
        gyro_noise_std_rad_per_s: 0.0       # static robots, no gyro in their model
        gyro_bias_std_rad_per_s: 0.0
      robot_a:
        motion:
          kind: static
          position_m: [0.0, 0.0, 0.0]
          velocity_m_per_s: [0.0, 0.0, 0.0]
          circle_centre_m: [0.0, 0.0, 0.0]
          rate_rad_per_s: 0.0
          period_s: 4.0                     # los_sinusoid only (issue 16: 20, 8, 4 s)
          attitude_rpy_rad: [0.0, 0.0, 0.0]
          yaw_rate_rad_per_s: 0.0
          waypoints_csv: ''
          sway:
            amplitude_m: [0.0, 0.0, 0.0]
            period_s: [0.0, 0.0, 0.0]
            ou_std_m: [0.0, 0.0, 0.0]
            ou_time_constant_s: 1.0
            amplitude_rad: [0.0, 0.0, 0.0]
            ou_std_rad: [0.0, 0.0, 0.0]
      robot_b:
        motion:
          kind: static
          position_m: [2.3, 0.0, 0.0]       # 2.30 m; the distance sweep is 0.92, 1.38, ...,
                                            # 5.06 m (--set field.robot_b.motion.position_m=...)
          velocity_m_per_s: [0.0, 0.0, 0.0] # speed sweep: constant_velocity (ANCHORS §1)
          circle_centre_m: [0.0, 0.0, 0.0]
          rate_rad_per_s: 0.0
          period_s: 4.0
          attitude_rpy_rad: [0.0, 0.0, 3.1415926536]   # facing robot A
          yaw_rate_rad_per_s: 0.0
          waypoints_csv: ''
          sway:
            amplitude_m: [0.0, 0.0, 0.0]
            period_s: [0.0, 0.0, 0.0]
            ou_std_m: [0.0, 0.0, 0.0]
            ou_time_constant_s: 1.0
            amplitude_rad: [0.0, 0.0, 0.0]
            ou_std_rad: [0.0, 0.0, 0.0]
      scoring:
        error_threshold_rad: 0.017453292520    # 1° (issue 14 item 9)
        acquisition_window_s: 1.0
        divergence_rad: 0.34906585040          # 20°
        final_fraction: 0.2                    # last 20 % (their metric)
        lock_deadline_s: 30.0                  # 60 iterations (assumption)
      estimator:                    # the scanning agent's tuning (optional keys; docs/field.md;
                                    # field.estimator.turns.* do not apply: the servo is at
                                    # rest when Vd is read, the robots scan simultaneously)
        at_rest:                    # both robots scan all the time, on orthogonal circles
          scan:
            points: 8               # an 8-point circle (their scan: 8 of 16 iterations)
            slot_harmonics: [1, 3]  # robot A at harmonic 1, robot B at 3: orthogonal
            slot_periods: [1, 1]
            radius_std_factor: 1.0  # radius = 1 angle std (P2)
            radius_min_rad: 0.004363323129985824       # 0.25° floor (the error counts it)
            radius_max_rad: 0.05235987755982989        # at most 3°
            radius_link_down_rad: 0.008726646259971648 # 0.5° while no message arrives
            lock_std_rad: 0.0                          # no lock value: the rule alone
          control:
            max_std_rad: 0.017453292519943295          # move once the angle std is < 1°
        scan:
          radius_resolution_rad: 0.026179938779914945  # radius in 1.5° quanta (assumption)
        control:
          gain: 1.0                 # u = e_hat: the whole estimated error in one step
        observability_window_samples: 8                # the observability figure's window
        search:
          max_rad: 0.6981317007977318                  # 40°: the spiral's reach (assumption)
          block_samples: 20         # the two spirals advance in alternate blocks of 20
                                    # samples, so that two searching robots meet (run 442)
        link:
          lost_snr: 10.0            # a sample under 10 photodiode noise stds is weak
          acquire_snr: 20.0         # back to tracking over 20 stds (assumption)
          lost_samples: 3           # 3 weak samples in a row: the link is lost (1.5 s here)
