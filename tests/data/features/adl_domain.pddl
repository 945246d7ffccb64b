; ADL: either types, types declared before their parents, a constant, disjunctive, implied,
; universal and existential preconditions, conditional and universal effects
(define (domain office)
  (:requirements :adl :typing)
  (:types cleaner manager - person
          person - agent
          robot - agent
          room)
  (:constants hall - room)
  (:predicates (in ?a - agent ?r - room) (door ?a ?b - room) (lit ?r - room) (tidy ?r - room)
               (has-key ?a - agent) (locked ?r - room))
  (:action walk
    :parameters (?a - (either person robot) ?from ?to - room)
    :precondition (and (in ?a ?from) (door ?from ?to)
                       (or (not (locked ?to)) (has-key ?a))
                       (imply (locked ?to) (lit ?from)))
    :effect (and (not (in ?a ?from)) (in ?a ?to)
                 (when (has-key ?a) (not (locked ?to)))))
  (:action switch-on-all
    :parameters (?a - manager)
    :precondition (in ?a hall)
    :effect (forall (?r - room) (lit ?r)))
  (:action tidy-up
    :parameters (?c - cleaner ?r - room)
    :precondition (and (in ?c ?r) (exists (?m - manager) (in ?m hall)) (forall (?x - robot) (not (in ?x ?r))))
    :effect (tidy ?r)))
