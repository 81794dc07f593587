"""scenario.py: what test_mutation_kills_scenario.py left alive (issue 13, item 2).
"""
