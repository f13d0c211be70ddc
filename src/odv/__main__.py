from odv.cli.main import main

raise SystemExit(main())
