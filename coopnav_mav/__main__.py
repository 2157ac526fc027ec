from coopnav_mav.cli import main

raise SystemExit(main())
