from utsim.cli import main

raise SystemExit(main())
