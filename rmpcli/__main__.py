from rmpcli.cli import main

main()
