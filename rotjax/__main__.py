from rotjax.cli import main

raise SystemExit(main())
