"""Shipped domains: one folder each with domain.pddl, rules/*.json artifacts and example problems."""
