from skellod_cli.cli import main

main()
