from sitl_sim.cli import main

raise SystemExit(main())
